//! The built-in full-body model: a template adult skeleton of about 1.75 m with the CMU 41-marker
//! set and one IMU per segment, embedded in the library (no file needed).
//!
//! Skeleton (`assets/fullbody.urdf`), joints as in the paper's eq. (4):
//!
//! | joint | kind | parent → child |
//! |---|---|---|
//! | `pelvis` | SE(3), floating base | `world` → `pelvis` |
//! | `lumbar`, `neck` | SO(3) | `pelvis` → `torso` → `head` |
//! | `shoulder_l/r` | SO(3) | `torso` → `upperarm_l/r` |
//! | `elbow_l/r` | SO(2), flexion | `upperarm_l/r` → `forearm_l/r` |
//! | `wrist_l/r` | SO(2), flexion | `forearm_l/r` → `hand_l/r` |
//! | `hip_l/r` | SO(3) | `pelvis` → `thigh_l/r` |
//! | `knee_l/r` | SO(2), flexion | `thigh_l/r` → `shank_l/r` |
//! | `ankle_l/r` | SO(2), dorsiflexion | `shank_l/r` → `foot_l/r` |
//!
//! 15 joints, 16 links (`world` and 15 segments), 32 degrees of freedom. World z up, the subject faces +x, left is +y;
//! every link frame is parallel to the world at the zero pose (upright, arms hanging, forearms
//! neutral with thumbs forward), so a joint's rotation is its child's rotation relative to its
//! parent in world-aligned axes and the Euler form's `XYZ` angles read as rotations about the
//! forward (x), left (y) and up (z) axes.
//!
//! The hands have a one-dof wrist (flexion/extension) rather than being fixed to the forearm:
//! the CMU `FIN` marker then follows wrist flexion instead of adding its full excursion to the
//! residual, and the wrist stays observable (one marker, three coordinates, one dof). There is no
//! forearm pronation: the forearm is fixed in the neutral position, which a subject's wrist
//! markers show as residuals when they turn the palm up or down.
//!
//! Markers (`assets/fullbody_layout.json`): the CMU set, placed by anatomical meaning (head band
//! `FHD`/`BHD`; `C7`, `T10`, `CLAV`, `STRN`, `RBAC` and the acromia `SHO` on the torso; `UPA`
//! and the lateral epicondyle `ELB` on the upper arm; `FRM` and the wrist-bar ends `WRA`
//! (thumb side) / `WRB` 7.5 cm either side of the wrist on the forearm; `FIN` over the second
//! metacarpal head; `FWT`/`BWT` on the pelvis; `THI` and the lateral epicondyle `KNE` on the
//! thigh; `SHN` and the lateral malleolus `ANK` on the shank; `HEE`, `TOE`, `MT5` on the foot).
//! Segment lengths and marker offsets are typical values checked against the median
//! inter-marker distances of CMU subjects 01 and 85; no subject fits them exactly, so expect
//! residuals of one to a few centimetres on real recordings (see the README).
//! No marker lies on a joint axis, and the set observes all 32 dof at the zero pose and at
//! random poses (`tests/builtin_model.rs`).
//!
//! IMUs: `<link>_imu` on each of the 15 segments, aligned with the link frame.
//!
//! A second marker layout, [`opensim_layout`], places the 41 markers of the OpenSim
//! full-body running set (Hamner et al.: `R.ASIS`, `V.Sacral`, thigh/shank clusters, …) on the
//! same skeleton, and [`pig_layout`] / [`pig_lower_layout`] the Vicon Plug-in Gait full-body
//! (39 markers and `SACR`) and lower-body (pelvis and legs, 17) sets.

use super::{Model, SensorLayout, UrdfOptions};

/// The skeleton, URDF text (no sensors).
pub const FULL_BODY_URDF: &str = include_str!("../../assets/fullbody.urdf");

/// The CMU 41-marker set and 15 IMUs, sensor-layout JSON.
pub const FULL_BODY_LAYOUT_JSON: &str = include_str!("../../assets/fullbody_layout.json");

/// The OpenSim full-body running marker set (41 markers, no IMUs), sensor-layout JSON.
pub const OPENSIM_LAYOUT_JSON: &str = include_str!("../../assets/fullbody_opensim_layout.json");

/// The Vicon Plug-in Gait full-body marker set (39 markers and `SACR`, no IMUs), layout JSON.
pub const PIG_LAYOUT_JSON: &str = include_str!("../../assets/fullbody_pig_layout.json");

/// The CMU 41 marker names in the CMU order (also the order of [`full_body`]'s markers).
pub const CMU_MARKERS: [&str; 41] = [
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC", "LSHO", "LUPA", "LELB",
    "LFRM", "LWRA", "LWRB", "LFIN", "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN", "LFWT",
    "RFWT", "LBWT", "RBWT", "LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5", "RTHI", "RKNE",
    "RSHN", "RANK", "RHEE", "RTOE", "RMT5",
];

// The embedded assets are constants of this crate, loaded and checked by
// `tests/builtin_model.rs`; failing to parse them is a build defect, not an input error.
const ASSET_DEFECT: &str = "the embedded built-in model assets are valid (tests/builtin_model.rs)";

/// The built-in skeleton in Lie form (floating SE(3) pelvis), without sensors.
pub fn skeleton() -> Model {
    let opts = UrdfOptions {
        floating_base: false,
        fuse: true,
    };
    Model::from_urdf_str(FULL_BODY_URDF, &opts).expect(ASSET_DEFECT)
}

/// The CMU marker set and the IMUs of [`full_body`], as a layout.
pub fn cmu_layout() -> SensorLayout {
    SensorLayout::from_json_str(FULL_BODY_LAYOUT_JSON).expect(ASSET_DEFECT)
}

/// The OpenSim full-body running marker set (the labels of the Hamner running trials), as a
/// layout on [`skeleton`]; the IMUs are those of [`cmu_layout`].
pub fn opensim_layout() -> SensorLayout {
    let markers = SensorLayout::from_json_str(OPENSIM_LAYOUT_JSON)
        .expect(ASSET_DEFECT)
        .markers;
    SensorLayout {
        markers,
        imus: cmu_layout().imus,
    }
}

/// The Vicon Plug-in Gait full-body set (head, trunk, arms, `LASI/RASI/LPSI/RPSI/SACR`, legs
/// with `THI/KNE/TIB/ANK/HEE/TOE`) on [`skeleton`], with the IMUs of [`cmu_layout`].
pub fn pig_layout() -> SensorLayout {
    SensorLayout {
        markers: SensorLayout::from_json_str(PIG_LAYOUT_JSON)
            .expect(ASSET_DEFECT)
            .markers,
        imus: cmu_layout().imus,
    }
}

/// The Plug-in Gait lower-body set: the markers of [`pig_layout`] on the pelvis and legs.
pub fn pig_lower_layout() -> SensorLayout {
    let lower = ["pelvis", "thigh", "shank", "foot"];
    let mut l = pig_layout();
    l.markers
        .retain(|m| lower.iter().any(|s| m.link.starts_with(s)));
    l
}

/// The built-in full-body model in Lie form: [`skeleton`] with the CMU 41-marker set and one IMU
/// per segment ([`cmu_layout`]). For the Euler baseline use `full_body().euler(EulerOrder::XYZ)`.
pub fn full_body() -> Model {
    skeleton().with_layout(&cmu_layout()).expect(ASSET_DEFECT)
}

/// [`skeleton`] with the OpenSim running marker set ([`opensim_layout`]).
pub fn full_body_opensim() -> Model {
    skeleton()
        .with_layout(&opensim_layout())
        .expect(ASSET_DEFECT)
}
