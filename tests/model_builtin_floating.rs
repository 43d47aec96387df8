//! Regression: `floating_base` on a URDF whose base already floats (the built-in body, whose
//! `world` link carries a floating joint) used to fail with "duplicate link name 'world'"; the
//! README's Python snippet loads the built-in model that way.

use lgekf_core::model::{builtin, Model, UrdfOptions};

#[test]
fn floating_base_on_an_already_floating_urdf_changes_nothing() {
    let opts = |floating_base| UrdfOptions {
        floating_base,
        fuse: true,
    };
    let plain = Model::from_urdf_str(builtin::FULL_BODY_URDF, &opts(false)).unwrap();
    let floating = Model::from_urdf_str(builtin::FULL_BODY_URDF, &opts(true)).unwrap();
    assert_eq!(plain.dof, floating.dof);
    assert_eq!(plain.links.len(), floating.links.len());
    let names = |m: &Model| m.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&plain), names(&floating));
}

#[test]
fn floating_base_still_adds_a_base_to_a_fixed_urdf() {
    let urdf = r#"<robot name="arm"><link name="base"/><link name="upper"/>
      <joint name="shoulder" type="spherical"><parent link="base"/><child link="upper"/></joint></robot>"#;
    let fixed = Model::from_urdf_str(urdf, &UrdfOptions::default()).unwrap();
    let floating = Model::from_urdf_str(
        urdf,
        &UrdfOptions {
            floating_base: true,
            fuse: true,
        },
    )
    .unwrap();
    assert_eq!(floating.dof, fixed.dof + 6);
}
