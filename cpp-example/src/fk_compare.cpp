// fk_compare: lgekf's forward kinematics against KDL's on one URDF.
//
//   fk_compare MODEL.urdf MARKERS.json [--configs N] [--seed S] [--tol METRES]
//
// The URDF is loaded by kdl_parser into a KDL::Tree and by lgekf (C API) twice: as written
// (LGEKF_MODEL_NO_FUSION: one coordinate per URDF joint, KDL's joint vector reordered by name) and
// in Lie form (revolute triples fused into SO(3) joints, whose rotation vectors come from the
// triple's angles through an Euler-mode lgekf filter). Every lgekf marker (read through the C API)
// becomes a fixed KDL segment on its link. For N random joint configurations (revolute angles
// uniform in [-pi, pi], prismatic in [-0.5, 0.5] m) it compares every marker's world position and
// every link's world pose. Exit status 1 if any difference exceeds the tolerance (default 1e-9 m).
#include "lgekf_kdl.hpp"

#include <kdl/treefksolverpos_recursive.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <random>

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Options {
  std::string urdf, layout;
  int configs = 1000;
  unsigned long seed = 1;
  double tol = 1e-9;
};

Options parse(int argc, char **argv) {
  Options o;
  std::vector<std::string> pos;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
      return argv[++i];
    };
    if (a == "--configs")
      o.configs = std::stoi(value());
    else if (a == "--seed")
      o.seed = std::stoul(value());
    else if (a == "--tol")
      o.tol = std::stod(value());
    else
      pos.push_back(a);
  }
  if (pos.size() != 2)
    throw std::runtime_error("usage: fk_compare MODEL.urdf MARKERS.json [--configs N] [--seed S] [--tol M]");
  o.urdf = pos[0];
  o.layout = pos[1];
  return o;
}

// World pose of `segment` in KDL; throws if KDL does not know it.
KDL::Frame kdl_pose(KDL::TreeFkSolverPos_recursive &fk, const KDL::JntArray &q,
                    const std::string &segment) {
  KDL::Frame f;
  if (fk.JntToCart(q, f, segment) < 0) throw std::runtime_error("KDL FK failed for " + segment);
  return f;
}

struct Errors {
  double marker = 0.0, link_position = 0.0, link_rotation = 0.0;
};

// Compares lgekf's markers and link poses (at coordinates q of `model`) with KDL's.
void compare(const lgekf_model *model, const lgx::ModelInfo &info, const std::vector<double> &q,
             const std::vector<Eigen::Vector3d> &kdl_markers,
             const std::map<std::string, KDL::Frame> &kdl_links, Errors &err) {
  std::vector<double> xyz(3 * info.markers.size()), T(16 * info.links.size());
  LGX_CHECK(lgekf_model_marker_positions(model, q.data(), q.size(), xyz.data(), xyz.size()));
  LGX_CHECK(lgekf_model_forward_kinematics(model, q.data(), q.size(), T.data(), T.size()));
  for (size_t i = 0; i < info.markers.size(); ++i) {
    Eigen::Vector3d p(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    err.marker = std::max(err.marker, (p - kdl_markers[i]).norm());
  }
  for (size_t l = 0; l < info.links.size(); ++l) {
    const KDL::Frame &f = kdl_links.at(info.links[l]);
    const double *t = &T[16 * l];
    Eigen::Matrix3d r;
    r << t[0], t[1], t[2], t[4], t[5], t[6], t[8], t[9], t[10];
    Eigen::Vector3d p(t[3], t[7], t[11]);
    err.link_position = std::max(err.link_position, (p - lgx::vector(f.p)).norm());
    err.link_rotation = std::max(err.link_rotation, (r - lgx::rotation(f.M)).norm());
  }
}

int run(const Options &o) {
  const std::string urdf = lgx::read_file(o.urdf), layout = lgx::read_file(o.layout);

  // lgekf: the URDF joints as written, and the Lie form.
  lgx::Model raw = lgx::load_model(urdf, layout, LGEKF_MODEL_NO_FUSION);
  lgx::Model lie = lgx::load_model(urdf, layout, 0);
  const lgx::ModelInfo raw_info = lgx::model_info(raw.get()), lie_info = lgx::model_info(lie.get());

  // KDL: the same URDF, markers as fixed segments on their links.
  KDL::Tree tree = lgx::kdl_tree_with_markers(urdf, raw_info);
  const auto kdl = lgx::kdl_joints(tree);
  const std::vector<unsigned> raw_index = lgx::kdl_index_of_offsets(raw_info, kdl);
  KDL::TreeFkSolverPos_recursive fk(tree);

  // An Euler-mode filter turns the triple's angles into the SO(3) joint rotations of the Lie form.
  lgekf_config cfg;
  LGX_CHECK(lgekf_config_default(&cfg));
  cfg.representation = LGEKF_REPRESENTATION_EULER;
  lgx::Filter euler = lgx::create_filter(lie.get(), cfg);
  lgx::Model euler_model = lgx::filter_model(euler.get());
  const lgx::ModelInfo euler_info = lgx::model_info(euler_model.get());
  const std::vector<unsigned> euler_index = lgx::kdl_index_of_offsets(euler_info, kdl);
  size_t n_lie = 0;
  LGX_CHECK(lgekf_model_lie_joint_count(euler_model.get(), &n_lie));
  std::vector<size_t> lie_joint_of(n_lie);  // Lie-form joint index -> joint of lie_info
  for (size_t i = 0; i < n_lie; ++i) {
    const char *name = nullptr;
    LGX_CHECK(lgekf_model_lie_joint_name(euler_model.get(), i, &name));
    lie_joint_of[i] = lie_info.joint(name);
  }
  size_t n_spherical = 0;
  for (const lgx::Joint &j : lie_info.joints) {
    if (j.kind == LGEKF_JOINT_FLOATING)
      throw std::runtime_error("fk_compare: floating joints are not handled (joint " + j.name + ")");
    n_spherical += j.kind == LGEKF_JOINT_SPHERICAL;
  }

  std::printf("fk_compare %s\n", o.urdf.c_str());
  std::printf("  KDL: %u segments, %u joints; lgekf: %zu links, %zu joints, %zu dof, %zu markers "
              "(Lie form: %zu joints, %zu of them SO(3))\n",
              tree.getNrOfSegments(), tree.getNrOfJoints(), raw_info.links.size(),
              raw_info.joints.size(), raw_info.dof, raw_info.markers.size(),
              lie_info.joints.size(), n_spherical);

  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> angle(-kPi, kPi), shift(-0.5, 0.5);
  KDL::JntArray q(tree.getNrOfJoints());
  std::vector<double> q_raw(raw_info.dof), q_euler(euler_info.dof), zeros(euler_info.dof, 0.0),
      q_lie(lie_info.dof), R(9 * n_lie);
  std::vector<Eigen::Vector3d> kdl_markers(raw_info.markers.size());
  std::map<std::string, KDL::Frame> kdl_links;
  Errors raw_err, lie_err;
  for (int c = 0; c < o.configs; ++c) {
    for (const auto &entry : kdl) q(entry.second.q_nr) = entry.second.prismatic ? shift(rng) : angle(rng);
    for (size_t i = 0; i < raw_info.markers.size(); ++i)
      kdl_markers[i] = lgx::vector(kdl_pose(fk, q, lgx::marker_segment(raw_info.markers[i].name)).p);
    for (const std::string &link : raw_info.links) kdl_links[link] = kdl_pose(fk, q, link);

    for (size_t k = 0; k < raw_info.dof; ++k) q_raw[k] = q(raw_index[k]);
    compare(raw.get(), raw_info, q_raw, kdl_markers, kdl_links, raw_err);

    for (size_t k = 0; k < euler_info.dof; ++k) q_euler[k] = q(euler_index[k]);
    LGX_CHECK(lgekf_set_state(euler.get(), q_euler.data(), q_euler.size(), zeros.data(), zeros.size(),
                              zeros.data(), zeros.size(), nullptr, 0));
    LGX_CHECK(lgekf_get_joint_rotations(euler.get(), R.data(), R.size()));
    for (size_t i = 0; i < n_lie; ++i) {
      const lgx::Joint &j = lie_info.joints[lie_joint_of[i]];
      if (j.kind == LGEKF_JOINT_SPHERICAL) {
        Eigen::Vector3d w = lgx::so3_log(lgx::rotation_rowmajor(&R[9 * i]));
        for (int k = 0; k < 3; ++k) q_lie[j.offset + k] = w[k];
      } else if (j.dof == 1) {
        q_lie[j.offset] = q(kdl.at(j.name).q_nr);
      }
    }
    compare(lie.get(), lie_info, q_lie, kdl_markers, kdl_links, lie_err);
  }

  const double worst = std::max({raw_err.marker, raw_err.link_position, lie_err.marker,
                                 lie_err.link_position});
  std::printf("  %d random configurations (seed %lu), max difference lgekf - KDL:\n", o.configs, o.seed);
  std::printf("  | lgekf model | marker position (m) | link position (m) | link rotation (Frobenius) |\n");
  std::printf("  |---|---|---|---|\n");
  std::printf("  | URDF joints (NO_FUSION) | %.3e | %.3e | %.3e |\n", raw_err.marker,
              raw_err.link_position, raw_err.link_rotation);
  std::printf("  | Lie form (SO(3) joints) | %.3e | %.3e | %.3e |\n", lie_err.marker,
              lie_err.link_position, lie_err.link_rotation);
  const bool ok = worst <= o.tol && std::max(raw_err.link_rotation, lie_err.link_rotation) <= o.tol;
  std::printf("fk_compare: max marker difference %.3e m (tolerance %.1e m): %s\n",
              std::max(raw_err.marker, lie_err.marker), o.tol, ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char **argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::exception &e) {
    std::fprintf(stderr, "fk_compare: %s\n", e.what());
    return 2;
  }
}
