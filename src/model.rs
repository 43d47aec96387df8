//! `lgekf_model_*`: loading a skeleton with its sensors, queries by index and name, forward
//! kinematics and the observability tests (markers; markers and IMUs) at a given state.

use std::ffi::CString;
use std::sync::Arc;

use libc::{c_char, c_double, size_t};

use super::error::{lgekf_status, lgekf_status::*, Error, Result};
use super::ptr;
use lgekf_core::analysis::observability;
use lgekf_core::kinematics::{forward_kinematics, marker_jacobians, marker_positions, Data};
use lgekf_core::lie::Element;
use lgekf_core::model::{JointKind, Model, ModelError, Representation, SensorLayout, UrdfOptions};

/// Loading flag: put a virtual root link `world` and a floating (SE(3)) joint
/// `world_to_<root>` above the URDF root (human URDFs start at a fixed pelvis).
pub const LGEKF_MODEL_FLOATING_BASE: u32 = 1;
/// Loading flag: do not fuse revolute triples into spherical (SO(3)) joints; every URDF joint
/// stays as written (use it to compare joint by joint with another library, e.g. KDL).
pub const LGEKF_MODEL_NO_FUSION: u32 = 2;

/// What a joint does (`lgekf_model_joint_kind`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_joint_kind {
    /// No motion, 0 dof.
    LGEKF_JOINT_FIXED = 0,
    /// Rotation about an axis, SO(2), 1 dof (rad).
    LGEKF_JOINT_REVOLUTE = 1,
    /// Translation along an axis, R, 1 dof (m).
    LGEKF_JOINT_PRISMATIC = 2,
    /// Free rotation, SO(3), 3 dof (rotation vector, rad).
    LGEKF_JOINT_SPHERICAL = 3,
    /// Free pose, SE(3), 6 dof, tangent [rho; phi].
    LGEKF_JOINT_FLOATING = 4,
}

/// How a model parametrises its joints (`lgekf_model_representation`, `lgekf_config`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_representation {
    /// Lie groups: SE(3) base, SO(3) spherical joints, SO(2) revolute, R prismatic (LG-EKF).
    LGEKF_REPRESENTATION_LIE = 0,
    /// Euler angles: every SO(3) joint as three revolute joints, the SE(3) base as three
    /// prismatic and three revolute joints (the classic EKF baseline).
    LGEKF_REPRESENTATION_EULER = 1,
}

/// An immutable skeleton (links, joints) with its markers and IMUs. Opaque.
///
/// Created by `lgekf_model_from_urdf_string`, `lgekf_model_from_urdf_file` or
/// `lgekf_filter_model`; freed by `lgekf_model_destroy`. Never changes after creation, so one
/// model may be used from any number of threads at once and shared by any number of filters
/// (each filter keeps its own reference: a model may be destroyed while its filters live).
pub struct lgekf_model {
    pub(crate) model: Arc<Model>,
    joint_names: Vec<CString>,
    link_names: Vec<CString>,
    marker_names: Vec<CString>,
    imu_names: Vec<CString>,
    lie_joint_names: Vec<CString>,
}

fn c_names<'a>(names: impl Iterator<Item = &'a String>, what: &str) -> Result<Vec<CString>> {
    names
        .map(|n| {
            CString::new(n.as_str()).map_err(|_| {
                Error::new(
                    LGEKF_INVALID_LAYOUT,
                    format!("{what} name {n:?} contains a NUL character"),
                )
            })
        })
        .collect()
}

impl lgekf_model {
    /// A handle over `model`, with the C copies of every name.
    pub(crate) fn new(model: Arc<Model>) -> Result<lgekf_model> {
        Ok(lgekf_model {
            joint_names: c_names(model.joints.iter().map(|j| &j.name), "joint")?,
            link_names: c_names(model.links.iter().map(|l| &l.name), "link")?,
            marker_names: c_names(model.markers.iter().map(|m| &m.name), "marker")?,
            imu_names: c_names(model.imus.iter().map(|m| &m.name), "IMU")?,
            lie_joint_names: c_names(model.lie_joint_names.iter(), "joint")?,
            model,
        })
    }
}

/// The configuration (one element per joint) whose per-joint tangent logs are `q` (length
/// `dof`, joints in model order at their offsets; fixed joints take no entries).
pub(crate) fn configuration_from_log(model: &Model, q: &[f64], what: &str) -> Result<Vec<Element>> {
    ptr::expect_len(q.len(), model.dof, what)?;
    ptr::finite(q, what)?;
    let config: Vec<Element> = model
        .joints
        .iter()
        .map(|j| match j.kind.factor() {
            Some(k) => Element::exp(k, &q[j.offset..j.offset + j.dof()]),
            None => Element::R(0.0),
        })
        .collect();
    // A rotation vector of norm beyond 1e154 overflows |φ|² in the exponential: a NaN element.
    for (e, j) in config.iter().zip(&model.joints) {
        let mut log = [0.0; 6];
        e.log(&mut log[..e.dim()]);
        if !log.iter().all(|v| v.is_finite()) {
            return Err(Error::new(
                LGEKF_NON_FINITE,
                format!(
                    "{what}: joint '{}' has a tangent too large to exponentiate (not finite)",
                    j.name
                ),
            ));
        }
    }
    Ok(config)
}

/// Writes the per-joint tangent logs of `config` into `out` (length `dof`).
pub(crate) fn configuration_to_log(model: &Model, config: &[Element], out: &mut [f64]) {
    for (j, e) in model.joints.iter().zip(config) {
        if j.dof() > 0 {
            e.log(&mut out[j.offset..j.offset + j.dof()]);
        }
    }
}

fn load(
    urdf: std::result::Result<Model, ModelError>,
    layout: Option<std::result::Result<SensorLayout, ModelError>>,
) -> Result<Box<lgekf_model>> {
    let mut model = urdf.map_err(Error::urdf)?;
    if let Some(layout) = layout {
        let layout = layout.map_err(Error::layout)?;
        model = model.with_layout(&layout).map_err(Error::layout)?;
    }
    Ok(Box::new(lgekf_model::new(Arc::new(model))?))
}

fn options(flags: u32) -> Result<UrdfOptions> {
    let known = LGEKF_MODEL_FLOATING_BASE | LGEKF_MODEL_NO_FUSION;
    if flags & !known != 0 {
        return Err(Error::new(
            LGEKF_INVALID_ARGUMENT,
            format!("unknown model flag bits 0x{:x}", flags & !known),
        ));
    }
    Ok(UrdfOptions {
        floating_base: flags & LGEKF_MODEL_FLOATING_BASE != 0,
        fuse: flags & LGEKF_MODEL_NO_FUSION == 0,
    })
}

/// Loads a model from URDF text and an optional JSON sensor layout.
///
/// `urdf`: the URDF document (NUL-terminated UTF-8). `layout_json`: a sensor layout
/// (`{"markers": [{"name", "link", "position"}], "imus": [{"name", "link", "position", "rpy" |
/// "quaternion_wxyz"}]}`, metres in the link frame), or NULL for none (IMUs may also come from
/// URDF `<sensor>` elements). `flags`: 0, or `LGEKF_MODEL_FLOATING_BASE` and/or
/// `LGEKF_MODEL_NO_FUSION`. On success `*out_model` receives a new model owned by the caller,
/// to be freed with `lgekf_model_destroy`.
///
/// Errors: `LGEKF_NULL_POINTER`, `LGEKF_INVALID_ARGUMENT` (not UTF-8, unknown flags),
/// `LGEKF_INVALID_URDF`, `LGEKF_INVALID_LAYOUT`.
#[no_mangle]
pub extern "C" fn lgekf_model_from_urdf_string(
    urdf: *const c_char,
    layout_json: *const c_char,
    flags: u32,
    out_model: *mut *mut lgekf_model,
) -> lgekf_status {
    ffi_guard!({
        let out = c_arg!(mut out_model, "out_model")?;
        let urdf = c_arg!(str urdf, "urdf")?;
        let layout = c_arg!(opt_str layout_json, "layout_json")?;
        let opts = options(flags)?;
        let model = load(
            Model::from_urdf_str(urdf, &opts),
            layout.map(SensorLayout::from_json_str),
        )?;
        *out = Box::into_raw(model);
        Ok(())
    })
}

/// Loads a model from a URDF file and an optional JSON sensor-layout file (paths are
/// NUL-terminated UTF-8; `layout_path` may be NULL). Same flags, ownership and errors as
/// `lgekf_model_from_urdf_string`, plus `LGEKF_IO_ERROR` for a file that cannot be read.
#[no_mangle]
pub extern "C" fn lgekf_model_from_urdf_file(
    urdf_path: *const c_char,
    layout_path: *const c_char,
    flags: u32,
    out_model: *mut *mut lgekf_model,
) -> lgekf_status {
    ffi_guard!({
        let out = c_arg!(mut out_model, "out_model")?;
        let path = c_arg!(str urdf_path, "urdf_path")?;
        let layout = c_arg!(opt_str layout_path, "layout_path")?;
        let opts = options(flags)?;
        let model = load(
            Model::from_urdf_file(path, &opts),
            layout.map(SensorLayout::from_json_file),
        )?;
        *out = Box::into_raw(model);
        Ok(())
    })
}

/// Loads an OpenSim 4 or 3.x `.osim` model (bodies, joints incl. CustomJoint splines, its MarkerSet)
/// and, when `marker_set_path` is not NULL, an OpenSim marker-set XML whose markers are added
/// (replacing same-named ones). Paths are NUL-terminated UTF-8. The model is the Lie form
/// (revolute triples fused into SO(3), the ground joint into SE(3)); joint names are the
/// OpenSim coordinate names for one-dof joints and the OpenSim joint names for fused ones.
/// Errors: `LGEKF_IO_ERROR` for a file that cannot be read, `LGEKF_INVALID_URDF` for a
/// malformed or unsupported model or marker set (the message says what).
#[no_mangle]
pub extern "C" fn lgekf_model_from_osim_file(
    osim_path: *const c_char,
    marker_set_path: *const c_char,
    out_model: *mut *mut lgekf_model,
) -> lgekf_status {
    ffi_guard!({
        let out = c_arg!(mut out_model, "out_model")?;
        let path = c_arg!(str osim_path, "osim_path")?;
        let set = c_arg!(opt_str marker_set_path, "marker_set_path")?;
        let io_err = |e: lgekf_io::IoError| {
            let unreadable = e
                .file()
                .is_some_and(|f| !f.is_file() || std::fs::File::open(f).is_err());
            if unreadable {
                Error::new(LGEKF_IO_ERROR, e.to_string())
            } else {
                Error::new(LGEKF_INVALID_URDF, format!("OpenSim model: {e}"))
            }
        };
        let mut osim = lgekf_io::read_osim(path).map_err(io_err)?;
        if let Some(set) = set {
            let markers = lgekf_io::read_marker_set(set).map_err(io_err)?;
            osim = osim.with_marker_set(&markers).map_err(io_err)?;
        }
        *out = Box::into_raw(Box::new(lgekf_model::new(Arc::new(osim.model))?));
        Ok(())
    })
}

/// Frees a model handle. NULL is a no-op. Filters created from it are not affected (each
/// keeps its own reference); names obtained from it become invalid.
#[no_mangle]
pub extern "C" fn lgekf_model_destroy(model: *mut lgekf_model) {
    ffi_guard!(or () => { drop(c_arg!(take model)) })
}

/// Runs `f` on the model behind `model`, writing its result to `out` on success.
fn query<T>(
    model: *const lgekf_model,
    out: *mut T,
    f: impl FnOnce(&lgekf_model) -> Result<T>,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        let out = c_arg!(mut out, "out")?;
        *out = f(m)?;
        Ok(())
    })
}

fn at<'a, T>(items: &'a [T], index: usize, what: &str) -> Result<&'a T> {
    items.get(index).ok_or_else(|| {
        Error::new(
            LGEKF_INDEX_OUT_OF_RANGE,
            format!("{what} index {index} out of range (count {})", items.len()),
        )
    })
}

fn index_by_name(
    model: *const lgekf_model,
    name: *const c_char,
    out: *mut size_t,
    what: &'static str,
    find: impl FnOnce(&Model, &str) -> Option<usize>,
) -> lgekf_status {
    query(model, out, |m| {
        let n = c_arg!(str name, "name")?;
        find(&m.model, n)
            .ok_or_else(|| Error::new(LGEKF_UNKNOWN_NAME, format!("no {what} named '{n}'")))
    })
}

/// Number of position coordinates `dof` (the tangent dimension p of all joints together).
#[no_mangle]
pub extern "C" fn lgekf_model_dof(model: *const lgekf_model, out_dof: *mut size_t) -> lgekf_status {
    query(model, out_dof, |m| Ok(m.model.dof))
}

/// The model's representation (an `lgekf_representation` value).
#[no_mangle]
pub extern "C" fn lgekf_model_representation(
    model: *const lgekf_model,
    out_representation: *mut i32,
) -> lgekf_status {
    query(model, out_representation, |m| {
        Ok(match m.model.representation {
            Representation::Lie => lgekf_representation::LGEKF_REPRESENTATION_LIE,
            Representation::Euler => lgekf_representation::LGEKF_REPRESENTATION_EULER,
        } as i32)
    })
}

/// Number of joints (fixed joints included), in model (depth-first) order.
#[no_mangle]
pub extern "C" fn lgekf_model_joint_count(
    model: *const lgekf_model,
    out_count: *mut size_t,
) -> lgekf_status {
    query(model, out_count, |m| Ok(m.model.joints.len()))
}

/// Name of joint `index`. The string is owned by the model and valid until
/// `lgekf_model_destroy`.
#[no_mangle]
pub extern "C" fn lgekf_model_joint_name(
    model: *const lgekf_model,
    index: size_t,
    out_name: *mut *const c_char,
) -> lgekf_status {
    query(model, out_name, |m| {
        Ok(at(&m.joint_names, index, "joint")?.as_ptr())
    })
}

/// Kind of joint `index` (an `lgekf_joint_kind` value).
#[no_mangle]
pub extern "C" fn lgekf_model_joint_kind(
    model: *const lgekf_model,
    index: size_t,
    out_kind: *mut i32,
) -> lgekf_status {
    use lgekf_joint_kind::*;
    query(model, out_kind, |m| {
        Ok(match at(&m.model.joints, index, "joint")?.kind {
            JointKind::Fixed => LGEKF_JOINT_FIXED,
            JointKind::Revolute { .. } => LGEKF_JOINT_REVOLUTE,
            JointKind::Prismatic { .. } => LGEKF_JOINT_PRISMATIC,
            JointKind::Spherical => LGEKF_JOINT_SPHERICAL,
            JointKind::Floating => LGEKF_JOINT_FLOATING,
        } as i32)
    })
}

/// Degrees of freedom of joint `index` (0, 1, 3 or 6).
#[no_mangle]
pub extern "C" fn lgekf_model_joint_dof(
    model: *const lgekf_model,
    index: size_t,
    out_dof: *mut size_t,
) -> lgekf_status {
    query(model, out_dof, |m| {
        Ok(at(&m.model.joints, index, "joint")?.dof())
    })
}

/// Offset of joint `index`'s coordinates in every flat per-dof array (positions, velocities,
/// accelerations): they occupy `[offset, offset + dof)`.
#[no_mangle]
pub extern "C" fn lgekf_model_joint_offset(
    model: *const lgekf_model,
    index: size_t,
    out_offset: *mut size_t,
) -> lgekf_status {
    query(model, out_offset, |m| {
        Ok(at(&m.model.joints, index, "joint")?.offset)
    })
}

/// Parent and child link indices of joint `index`.
#[no_mangle]
pub extern "C" fn lgekf_model_joint_links(
    model: *const lgekf_model,
    index: size_t,
    out_parent: *mut size_t,
    out_child: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        let parent = c_arg!(mut out_parent, "out_parent")?;
        let child = c_arg!(mut out_child, "out_child")?;
        let j = at(&m.model.joints, index, "joint")?;
        (*parent, *child) = (j.parent, j.child);
        Ok(())
    })
}

/// Index of the joint called `name`; `LGEKF_UNKNOWN_NAME` if there is none.
#[no_mangle]
pub extern "C" fn lgekf_model_joint_index(
    model: *const lgekf_model,
    name: *const c_char,
    out_index: *mut size_t,
) -> lgekf_status {
    index_by_name(model, name, out_index, "joint", Model::joint_index)
}

/// Number of links; link 0 is the root, fixed to the world.
#[no_mangle]
pub extern "C" fn lgekf_model_link_count(
    model: *const lgekf_model,
    out_count: *mut size_t,
) -> lgekf_status {
    query(model, out_count, |m| Ok(m.model.links.len()))
}

/// Name of link `index` (owned by the model, valid until `lgekf_model_destroy`).
#[no_mangle]
pub extern "C" fn lgekf_model_link_name(
    model: *const lgekf_model,
    index: size_t,
    out_name: *mut *const c_char,
) -> lgekf_status {
    query(model, out_name, |m| {
        Ok(at(&m.link_names, index, "link")?.as_ptr())
    })
}

/// Index of the link called `name`; `LGEKF_UNKNOWN_NAME` if there is none.
#[no_mangle]
pub extern "C" fn lgekf_model_link_index(
    model: *const lgekf_model,
    name: *const c_char,
    out_index: *mut size_t,
) -> lgekf_status {
    index_by_name(model, name, out_index, "link", Model::link_index)
}

/// Number of markers; marker arrays hold them in this order.
#[no_mangle]
pub extern "C" fn lgekf_model_marker_count(
    model: *const lgekf_model,
    out_count: *mut size_t,
) -> lgekf_status {
    query(model, out_count, |m| Ok(m.model.markers.len()))
}

/// Name of marker `index` (owned by the model, valid until `lgekf_model_destroy`).
#[no_mangle]
pub extern "C" fn lgekf_model_marker_name(
    model: *const lgekf_model,
    index: size_t,
    out_name: *mut *const c_char,
) -> lgekf_status {
    query(model, out_name, |m| {
        Ok(at(&m.marker_names, index, "marker")?.as_ptr())
    })
}

/// Index of the marker called `name`; `LGEKF_UNKNOWN_NAME` if there is none.
#[no_mangle]
pub extern "C" fn lgekf_model_marker_index(
    model: *const lgekf_model,
    name: *const c_char,
    out_index: *mut size_t,
) -> lgekf_status {
    index_by_name(model, name, out_index, "marker", Model::marker_index)
}

/// Placement of marker `index`: the link it is fixed to and its position in that link's frame
/// (`xyz`, `xyz_len` = 3, metres).
#[no_mangle]
pub extern "C" fn lgekf_model_marker_position(
    model: *const lgekf_model,
    index: size_t,
    out_link: *mut size_t,
    xyz: *mut c_double,
    xyz_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        let link = c_arg!(mut out_link, "out_link")?;
        let xyz = c_arg!(out_slice xyz, xyz_len, 3, "xyz")?;
        let mk = at(&m.model.markers, index, "marker")?;
        *link = mk.link;
        xyz.copy_from_slice(mk.position.as_slice());
        Ok(())
    })
}

/// Number of IMUs; IMU arrays hold them in this order.
#[no_mangle]
pub extern "C" fn lgekf_model_imu_count(
    model: *const lgekf_model,
    out_count: *mut size_t,
) -> lgekf_status {
    query(model, out_count, |m| Ok(m.model.imus.len()))
}

/// Name of IMU `index` (owned by the model, valid until `lgekf_model_destroy`).
#[no_mangle]
pub extern "C" fn lgekf_model_imu_name(
    model: *const lgekf_model,
    index: size_t,
    out_name: *mut *const c_char,
) -> lgekf_status {
    query(model, out_name, |m| {
        Ok(at(&m.imu_names, index, "IMU")?.as_ptr())
    })
}

/// Index of the IMU called `name`; `LGEKF_UNKNOWN_NAME` if there is none.
#[no_mangle]
pub extern "C" fn lgekf_model_imu_index(
    model: *const lgekf_model,
    name: *const c_char,
    out_index: *mut size_t,
) -> lgekf_status {
    index_by_name(model, name, out_index, "IMU", Model::imu_index)
}

/// Number of joints of the Lie form of the skeleton: the index space of joint rotations and
/// quaternions (`lgekf_get_joint_rotations`). Equal to the joint count for a Lie model; for an
/// Euler model the three parts of an expanded joint count once.
#[no_mangle]
pub extern "C" fn lgekf_model_lie_joint_count(
    model: *const lgekf_model,
    out_count: *mut size_t,
) -> lgekf_status {
    query(model, out_count, |m| Ok(m.model.lie_joint_names.len()))
}

/// Name of Lie-form joint `index` (owned by the model, valid until `lgekf_model_destroy`).
#[no_mangle]
pub extern "C" fn lgekf_model_lie_joint_name(
    model: *const lgekf_model,
    index: size_t,
    out_name: *mut *const c_char,
) -> lgekf_status {
    query(model, out_name, |m| {
        Ok(at(&m.lie_joint_names, index, "Lie joint")?.as_ptr())
    })
}

/// Forward kinematics: the world pose of every link at configuration `q`.
///
/// `q`: `dof` position coordinates, the per-joint tangent logs in joint order (revolute: angle
/// in rad; prismatic: metres; spherical: rotation vector; floating: SE(3) log `[rho; phi]`;
/// see `lgekf_get_state`). `world_T_link`: `16 · links` doubles, one row-major 4×4 homogeneous
/// matrix per link (`p_world = world_T_link · p_link`).
#[no_mangle]
pub extern "C" fn lgekf_model_forward_kinematics(
    model: *const lgekf_model,
    q: *const c_double,
    q_len: size_t,
    world_T_link: *mut c_double,
    world_T_link_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = &c_arg!(ref model, "model")?.model;
        let q = c_arg!(slice q, q_len, "q")?;
        let nl = m.links.len();
        let out = c_arg!(out_slice world_T_link, world_T_link_len, 16 * nl, "world_T_link")?;
        let config = configuration_from_log(m, q, "q")?;
        let mut data = Data::new(m);
        forward_kinematics(m, &mut data, &config);
        for (l, t) in out.chunks_exact_mut(16).enumerate() {
            let (r, p) = (data.world_R_link[l], data.world_p_link[l]);
            for i in 0..3 {
                t[4 * i..4 * i + 3].copy_from_slice(&[r[(i, 0)], r[(i, 1)], r[(i, 2)]]);
                t[4 * i + 3] = p[i];
            }
            t[12..].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        }
        Ok(())
    })
}

/// World positions of every marker at configuration `q` (layout as in
/// `lgekf_model_forward_kinematics`): `xyz` holds `3 · markers` doubles, x, y, z per marker.
#[no_mangle]
pub extern "C" fn lgekf_model_marker_positions(
    model: *const lgekf_model,
    q: *const c_double,
    q_len: size_t,
    xyz: *mut c_double,
    xyz_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = &c_arg!(ref model, "model")?.model;
        let q = c_arg!(slice q, q_len, "q")?;
        let out = c_arg!(out_slice xyz, xyz_len, 3 * m.markers.len(), "xyz")?;
        let config = configuration_from_log(m, q, "q")?;
        let mut data = Data::new(m);
        forward_kinematics(m, &mut data, &config);
        marker_positions(m, &mut data);
        for (o, p) in out.chunks_exact_mut(3).zip(&data.marker_world) {
            o.copy_from_slice(p.as_slice());
        }
        Ok(())
    })
}

/// Observability of the marker set at configuration `q` (paper eq. 24): the rank of the stacked
/// marker Jacobian (full rank = `dof`; a singular value below 1e-9·σ_max counts as zero). Markers
/// only: with IMUs use `lgekf_model_sensor_observability`.
///
/// `use_markers`: one byte per marker, non-zero = use it, or NULL (with length 0) for all.
/// Outputs: `*out_rank`; optional arrays (NULL with length 0 to skip): `singular_values`
/// (`dof`, descending), `joint_unobservable` (one byte per joint: 1 if the null space moves it),
/// `marker_on_axis` (one byte per marker: 1 if it lies on the axis from its joint to a child
/// joint, which hides that joint's rotation about the axis, paper III.D).
#[no_mangle]
pub extern "C" fn lgekf_model_observability(
    model: *const lgekf_model,
    q: *const c_double,
    q_len: size_t,
    use_markers: *const u8,
    use_markers_len: size_t,
    out_rank: *mut size_t,
    singular_values: *mut c_double,
    singular_values_len: size_t,
    joint_unobservable: *mut u8,
    joint_unobservable_len: size_t,
    marker_on_axis: *mut u8,
    marker_on_axis_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = &c_arg!(ref model, "model")?.model;
        let q = c_arg!(slice q, q_len, "q")?;
        let rank = c_arg!(mut out_rank, "out_rank")?;
        let (p, nj, nm) = (m.dof, m.joints.len(), m.markers.len());
        let bytes = c_arg!(slice use_markers, use_markers_len, "use_markers")?;
        let use_markers: Option<Vec<bool>> = if use_markers.is_null() {
            None
        } else {
            ptr::expect_len(bytes.len(), nm, "use_markers")?;
            Some(bytes.iter().map(|&b| b != 0).collect())
        };
        let optional = |len: usize, expected: usize, what: &str| {
            if len == 0 {
                Ok(())
            } else {
                ptr::expect_len(len, expected, what)
            }
        };
        optional(singular_values_len, p, "singular_values")?;
        optional(joint_unobservable_len, nj, "joint_unobservable")?;
        optional(marker_on_axis_len, nm, "marker_on_axis")?;
        let sv = c_arg!(out_slice singular_values, singular_values_len, singular_values_len, "singular_values")?;
        let ju = c_arg!(out_slice joint_unobservable, joint_unobservable_len, joint_unobservable_len, "joint_unobservable")?;
        let ma = c_arg!(out_slice marker_on_axis, marker_on_axis_len, marker_on_axis_len, "marker_on_axis")?;
        let config = configuration_from_log(m, q, "q")?;
        // The SVD does not return on a NaN or infinite Jacobian (huge but finite q can make one).
        let mut data = Data::new(m);
        forward_kinematics(m, &mut data, &config);
        marker_positions(m, &mut data);
        marker_jacobians(m, &mut data);
        if !data.marker_jac.iter().all(|v| v.is_finite()) {
            return Err(Error::new(
                LGEKF_NON_FINITE,
                "q: the marker Jacobian at this configuration is not finite (a coordinate too large)",
            ));
        }
        let report = observability(m, &config, use_markers.as_deref());
        *rank = report.rank;
        for (o, s) in sv
            .iter_mut()
            .zip(report.singular_values.iter().chain(std::iter::repeat(&0.0)))
        {
            *o = *s;
        }
        for (o, j) in ju.iter_mut().zip(&m.joints) {
            *o = u8::from(report.unobservable_joints.contains(&j.name));
        }
        for (o, mk) in ma.iter_mut().zip(&m.markers) {
            *o = u8::from(
                report
                    .markers_on_axes
                    .iter()
                    .any(|(name, _)| name == &mk.name),
            );
        }
        Ok(())
    })
}

/// Observability of every sensor (markers, gyroscopes, accelerometers) at the state `q`,
/// `omega`, `alpha` from the Lie derivatives of the measurements along the constant-acceleration
/// model (paper III.C, eq. 24 extended to IMUs; see `lgekf_core::analysis::sensor_observability`).
///
/// `omega`, `alpha`: `dof` body-frame rates each, or NULL with length 0 for zero (at rest).
/// `use_markers` / `use_imus`: one byte per marker / IMU, non-zero = use it, or NULL (length 0)
/// for all. `gravity`: 3 doubles (world, m/s²), or NULL (length 0) for (0, 0, −9.81).
/// Outputs: `*out_rank` (over the positions: `dof` = every configuration can be told apart,
/// whatever the rates), `*out_state_rank` (over the whole state, of `3·dof`); optional arrays
/// (NULL with length 0 to skip): `singular_values` (`3·dof`, descending), `joint_unobservable`
/// (one byte per joint); `descriptions`: what the layout cannot see, one line per direction
/// ("whole-body heading (rotation about the vertical)", "lumbar twist (rotation about the
/// vertical)", …), NUL-terminated UTF-8. `*out_descriptions_len` receives the bytes needed
/// including the NUL; pass `descriptions` NULL with length 0 to ask for that size only. A
/// buffer that is too small is `LGEKF_SIZE_MISMATCH` (nothing written).
#[no_mangle]
pub extern "C" fn lgekf_model_sensor_observability(
    model: *const lgekf_model,
    q: *const c_double,
    q_len: size_t,
    omega: *const c_double,
    omega_len: size_t,
    alpha: *const c_double,
    alpha_len: size_t,
    use_markers: *const u8,
    use_markers_len: size_t,
    use_imus: *const u8,
    use_imus_len: size_t,
    gravity: *const c_double,
    gravity_len: size_t,
    out_rank: *mut size_t,
    out_state_rank: *mut size_t,
    singular_values: *mut c_double,
    singular_values_len: size_t,
    joint_unobservable: *mut u8,
    joint_unobservable_len: size_t,
    descriptions: *mut c_char,
    descriptions_len: size_t,
    out_descriptions_len: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = &c_arg!(ref model, "model")?.model;
        let q = c_arg!(slice q, q_len, "q")?;
        let (p, nj) = (m.dof, m.joints.len());
        let rates = |s: &[f64], what: &str| -> Result<Vec<f64>> {
            if s.is_empty() {
                return Ok(vec![0.0; p]);
            }
            ptr::expect_len(s.len(), p, what)?;
            ptr::finite(s, what)?;
            Ok(s.to_vec())
        };
        let omega = rates(c_arg!(slice omega, omega_len, "omega")?, "omega")?;
        let alpha = rates(c_arg!(slice alpha, alpha_len, "alpha")?, "alpha")?;
        let mask = |bytes: &[u8], count: usize, what: &str| -> Result<Option<Vec<bool>>> {
            if bytes.is_empty() && count > 0 {
                return Ok(None);
            }
            ptr::expect_len(bytes.len(), count, what)?;
            Ok(Some(bytes.iter().map(|&b| b != 0).collect()))
        };
        let markers = c_arg!(slice use_markers, use_markers_len, "use_markers")?;
        let markers = mask(markers, m.markers.len(), "use_markers")?;
        let imus = mask(
            c_arg!(slice use_imus, use_imus_len, "use_imus")?,
            m.imus.len(),
            "use_imus",
        )?;
        let g = c_arg!(slice gravity, gravity_len, "gravity")?;
        let mut options = lgekf_core::analysis::ObservabilityOptions::default();
        if !g.is_empty() {
            ptr::expect_len(g.len(), 3, "gravity")?;
            ptr::finite(g, "gravity")?;
            options.gravity = lgekf_core::lie::Vec3::new(g[0], g[1], g[2]);
        }
        let rank = c_arg!(mut out_rank, "out_rank")?;
        let state_rank = c_arg!(mut out_state_rank, "out_state_rank")?;
        let text_len = c_arg!(mut out_descriptions_len, "out_descriptions_len")?;
        let optional = |len: usize, expected: usize, what: &str| {
            if len == 0 {
                Ok(())
            } else {
                ptr::expect_len(len, expected, what)
            }
        };
        optional(singular_values_len, 3 * p, "singular_values")?;
        optional(joint_unobservable_len, nj, "joint_unobservable")?;
        let sv = c_arg!(out_slice singular_values, singular_values_len, singular_values_len, "singular_values")?;
        let ju = c_arg!(out_slice joint_unobservable, joint_unobservable_len, joint_unobservable_len, "joint_unobservable")?;
        let text =
            c_arg!(out_slice descriptions, descriptions_len, descriptions_len, "descriptions")?;
        let config = configuration_from_log(m, q, "q")?;
        let report = lgekf_core::analysis::sensor_observability(
            m,
            &config,
            &omega,
            &alpha,
            markers.as_deref(),
            imus.as_deref(),
            &options,
        );
        let lines: Vec<&str> = report
            .directions
            .iter()
            .map(|d| d.description.as_str())
            .collect();
        let joined = lines.join("\n");
        let needed = joined.len() + 1;
        if !text.is_empty() && text.len() < needed {
            return Err(Error::new(
                LGEKF_SIZE_MISMATCH,
                format!("descriptions: needs {needed} bytes, got {}", text.len()),
            ));
        }
        if !text.is_empty() {
            for (o, b) in text
                .iter_mut()
                .zip(joined.bytes().chain(std::iter::once(0)))
            {
                *o = b as c_char;
            }
        }
        *rank = report.rank;
        *state_rank = report.state_rank;
        *text_len = needed;
        for (o, s) in sv
            .iter_mut()
            .zip(report.singular_values.iter().chain(std::iter::repeat(&0.0)))
        {
            *o = *s;
        }
        for (o, j) in ju.iter_mut().zip(&m.joints) {
            *o = u8::from(report.unobservable_joints.contains(&j.name));
        }
        Ok(())
    })
}
