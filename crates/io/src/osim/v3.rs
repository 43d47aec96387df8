//! OpenSim 3.x (and 2.x) models: every `<Body>` of the `BodySet` holds its own `<Joint>` with one
//! joint element (`CustomJoint`, `PinJoint`, `WeldJoint`, ...) naming its `parent_body`, the joint
//! frame in the parent (`location_in_parent`, `orientation_in_parent`) and in the child
//! (`location`, `orientation`), its `CoordinateSet` and, for a `CustomJoint`, the same
//! `SpatialTransform` as 4.x. They map onto the 4.x representation: the parent offset is
//! `P_T_F = [Rxyz(orientation_in_parent), location_in_parent]`, the child offset
//! `B_T_M = [Rxyz(orientation), location]` (eq. O4, body-fixed X-Y-Z as 4.x offset frames).

use roxmltree::Node;

use super::{child, name_of, pose, text_of, vec3, xyz_rotation, IoError, JointSource};

/// `(ground, bodies, joints)` of a 3.x model: the ground is the body without a joint (named
/// `ground` when several lack one); every other body must carry exactly one joint element.
pub(super) fn joints<'a, 'i>(
    model: Node<'a, 'i>,
) -> Result<(String, Vec<String>, Vec<JointSource<'a, 'i>>), IoError> {
    let set = child(model, "BodySet").ok_or_else(|| {
        IoError::new("no <JointSet> (OpenSim 4) and no <BodySet> with joints (OpenSim 3)")
    })?;
    let objects = child(set, "objects").unwrap_or(set);
    let list: Vec<Node> = objects
        .children()
        .filter(|c| c.has_tag_name("Body"))
        .collect();
    let bodies: Vec<String> = list.iter().map(|b| name_of(*b)).collect();
    if !list.iter().any(|b| child(*b, "Joint").is_some()) {
        return Err(IoError::new(
            "no <JointSet> (OpenSim 4) and no <Joint> inside a <Body> (OpenSim 3)",
        ));
    }
    let mut jointless = Vec::new();
    let mut out = Vec::new();
    for b in &list {
        let body = name_of(*b);
        let elements: Vec<Node> = child(*b, "Joint")
            .map(|j| j.children().filter(|c| c.is_element()).collect())
            .unwrap_or_default();
        let j = match elements.as_slice() {
            [] => {
                jointless.push(body);
                continue;
            }
            [j] => *j,
            more => {
                return Err(IoError::new(format!(
                    "body '{body}': its <Joint> holds {} joint elements, expected one",
                    more.len()
                )))
            }
        };
        let name = name_of(j);
        let what = format!("joint '{name}' of body '{body}'");
        if text_of(j, "reverse").is_some_and(|t| t.eq_ignore_ascii_case("true")) {
            return Err(IoError::new(format!(
                "{what}: reversed joints (<reverse>true</reverse>) are not supported"
            )));
        }
        let parent = text_of(j, "parent_body")
            .filter(|p| !p.is_empty())
            .ok_or_else(|| IoError::new(format!("{what}: no <parent_body>")))?;
        if !bodies.contains(&parent) {
            return Err(IoError::new(format!(
                "{what}: parent body '{parent}' is not in the BodySet"
            )));
        }
        let parent_offset = pose(
            xyz_rotation(&vec3(j, "orientation_in_parent", &what)?),
            vec3(j, "location_in_parent", &what)?,
        );
        let child_offset = pose(
            xyz_rotation(&vec3(j, "orientation", &what)?),
            vec3(j, "location", &what)?,
        );
        let coordinates = child(j, "CoordinateSet")
            .map(|cs| {
                cs.descendants()
                    .filter(|c| c.has_tag_name("Coordinate"))
                    .collect()
            })
            .unwrap_or_default();
        out.push(JointSource {
            node: j,
            name,
            parent,
            parent_offset,
            child: body,
            child_offset,
            coordinates,
        });
    }
    let ground = match jointless.as_slice() {
        [g] => g.clone(),
        [] => {
            return Err(IoError::new(
                "OpenSim 3 model: no ground (every body of the BodySet has a joint)",
            ))
        }
        more => match more.iter().find(|g| g.as_str() == "ground") {
            Some(g) => {
                let others: Vec<&String> = more.iter().filter(|b| *b != g).collect();
                return Err(IoError::new(format!(
                    "OpenSim 3 model: bodies {others:?} have no joint"
                )));
            }
            None => {
                return Err(IoError::new(format!(
                    "OpenSim 3 model: bodies {more:?} have no joint and none is 'ground'"
                )))
            }
        },
    };
    Ok((ground, bodies, out))
}
