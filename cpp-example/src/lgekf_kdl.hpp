// Glue between lgekf's C API and KDL/Eigen, shared by fk_compare and euler_ekf_kdl.
//
// - RAII handles for lgekf models and filters, and a CHECK that turns a status into an exception
//   carrying lgekf_last_error_message();
// - the model as plain C++ data (joints, links, markers) read through the C API;
// - a KDL tree from the same URDF with every lgekf marker added as a fixed segment on its link,
//   and the name map between KDL's joint numbers (q_nr) and lgekf's per-dof offsets;
// - SO(3)/SE(3) logarithms for lgekf_set_state (spherical: rotation vector; floating: [rho; phi]).
#pragma once

#include "lgekf.h"

#include <Eigen/Dense>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>
#include <kdl/tree.hpp>
#include <kdl_parser/kdl_parser.hpp>

#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace lgx {

// --- lgekf handles --------------------------------------------------------------------------

struct ModelDeleter {
  void operator()(lgekf_model *m) const { lgekf_model_destroy(m); }
};
struct FilterDeleter {
  void operator()(lgekf_filter *f) const { lgekf_destroy(f); }
};
using Model = std::unique_ptr<lgekf_model, ModelDeleter>;
using Filter = std::unique_ptr<lgekf_filter, FilterDeleter>;

// Throws with the call, the status name and the library's message when `status` is not OK.
inline void check(lgekf_status status, const char *call) {
  if (status != LGEKF_OK) {
    throw std::runtime_error(std::string(call) + " -> " + lgekf_status_string(status) + ": " +
                             lgekf_last_error_message());
  }
}
#define LGX_CHECK(call) ::lgx::check((call), #call)

inline std::string read_file(const std::string &path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Loads a model from URDF text and a JSON sensor layout (text; empty for none).
inline Model load_model(const std::string &urdf, const std::string &layout, uint32_t flags) {
  lgekf_model *m = nullptr;
  LGX_CHECK(lgekf_model_from_urdf_string(urdf.c_str(), layout.empty() ? nullptr : layout.c_str(),
                                         flags, &m));
  return Model(m);
}

inline Filter create_filter(const lgekf_model *model, const lgekf_config &cfg) {
  lgekf_filter *f = nullptr;
  LGX_CHECK(lgekf_create(model, &cfg, &f));
  return Filter(f);
}

// The model a filter runs on (the Euler form for an EULER filter).
inline Model filter_model(const lgekf_filter *f) {
  lgekf_model *m = nullptr;
  LGX_CHECK(lgekf_filter_model(f, &m));
  return Model(m);
}

// --- the model as C++ data ------------------------------------------------------------------

struct Joint {
  std::string name;
  int32_t kind = LGEKF_JOINT_FIXED;  // an lgekf_joint_kind
  size_t dof = 0, offset = 0;        // coordinates [offset, offset + dof) of every per-dof array
  size_t parent = 0, child = 0;      // link indices
};

struct Marker {
  std::string name;
  size_t link = 0;
  Eigen::Vector3d position;  // in the link frame (m)
};

struct ModelInfo {
  size_t dof = 0;
  std::vector<Joint> joints;
  std::vector<std::string> links;
  std::vector<Marker> markers;

  size_t joint(const std::string &name) const {
    for (size_t i = 0; i < joints.size(); ++i)
      if (joints[i].name == name) return i;
    throw std::runtime_error("no joint " + name);
  }
};

inline ModelInfo model_info(const lgekf_model *m) {
  ModelInfo info;
  size_t nj = 0, nl = 0, nm = 0;
  LGX_CHECK(lgekf_model_dof(m, &info.dof));
  LGX_CHECK(lgekf_model_joint_count(m, &nj));
  LGX_CHECK(lgekf_model_link_count(m, &nl));
  LGX_CHECK(lgekf_model_marker_count(m, &nm));
  for (size_t i = 0; i < nl; ++i) {
    const char *name = nullptr;
    LGX_CHECK(lgekf_model_link_name(m, i, &name));
    info.links.emplace_back(name);
  }
  for (size_t i = 0; i < nj; ++i) {
    Joint j;
    const char *name = nullptr;
    LGX_CHECK(lgekf_model_joint_name(m, i, &name));
    j.name = name;
    LGX_CHECK(lgekf_model_joint_kind(m, i, &j.kind));
    LGX_CHECK(lgekf_model_joint_dof(m, i, &j.dof));
    LGX_CHECK(lgekf_model_joint_offset(m, i, &j.offset));
    LGX_CHECK(lgekf_model_joint_links(m, i, &j.parent, &j.child));
    info.joints.push_back(j);
  }
  for (size_t i = 0; i < nm; ++i) {
    Marker mk;
    const char *name = nullptr;
    double xyz[3];
    LGX_CHECK(lgekf_model_marker_name(m, i, &name));
    LGX_CHECK(lgekf_model_marker_position(m, i, &mk.link, xyz, 3));
    mk.name = name;
    mk.position = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
    info.markers.push_back(mk);
  }
  return info;
}

// --- KDL ------------------------------------------------------------------------------------

// The KDL segment that carries marker `name`.
inline std::string marker_segment(const std::string &name) { return "marker:" + name; }

// The URDF as a KDL tree, plus one fixed segment per marker of `info` on its link.
inline KDL::Tree kdl_tree_with_markers(const std::string &urdf, const ModelInfo &info) {
  KDL::Tree tree;
  if (!kdl_parser::treeFromString(urdf, tree)) throw std::runtime_error("kdl_parser failed");
  for (const Marker &mk : info.markers) {
    const Eigen::Vector3d &p = mk.position;
    KDL::Segment seg(marker_segment(mk.name), KDL::Joint(KDL::Joint::None),
                     KDL::Frame(KDL::Vector(p.x(), p.y(), p.z())));
    if (!tree.addSegment(seg, info.links[mk.link]))
      throw std::runtime_error("KDL has no segment " + info.links[mk.link] + " for marker " +
                               mk.name);
  }
  return tree;
}

struct KdlJoint {
  unsigned q_nr = 0;
  bool prismatic = false;
};

// Every moving joint of the tree by name, with its index in KDL's joint arrays.
inline std::map<std::string, KdlJoint> kdl_joints(const KDL::Tree &tree) {
  std::map<std::string, KdlJoint> out;
  for (const auto &entry : tree.getSegments()) {
    const KDL::Segment &seg = GetTreeElementSegment(entry.second);
    const KDL::Joint &j = seg.getJoint();
    if (j.getType() == KDL::Joint::None) continue;
    KdlJoint kj;
    kj.q_nr = GetTreeElementQNr(entry.second);
    kj.prismatic = j.getType() == KDL::Joint::TransAxis || j.getType() == KDL::Joint::TransX ||
                   j.getType() == KDL::Joint::TransY || j.getType() == KDL::Joint::TransZ;
    out[j.getName()] = kj;
  }
  return out;
}

// For a model of one-dof joints only (the Euler form, or loaded with LGEKF_MODEL_NO_FUSION):
// index[offset] = KDL q_nr of the joint at that offset. Throws if the two disagree on a joint.
inline std::vector<unsigned> kdl_index_of_offsets(const ModelInfo &info,
                                                  const std::map<std::string, KdlJoint> &kdl) {
  std::vector<unsigned> index(info.dof);
  if (kdl.size() != info.dof)
    throw std::runtime_error("KDL has " + std::to_string(kdl.size()) + " joints, lgekf " +
                             std::to_string(info.dof) + " dofs");
  for (const Joint &j : info.joints) {
    if (j.dof == 0) continue;
    if (j.dof != 1) throw std::runtime_error("joint " + j.name + " is not a one-dof joint");
    auto it = kdl.find(j.name);
    if (it == kdl.end()) throw std::runtime_error("KDL has no joint " + j.name);
    index[j.offset] = it->second.q_nr;
  }
  return index;
}

inline Eigen::Matrix3d rotation(const KDL::Rotation &r) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) m(i, k) = r(i, k);
  return m;
}

inline Eigen::Vector3d vector(const KDL::Vector &v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

// --- Lie groups (lgekf's tangent coordinates) -------------------------------------------------

inline Eigen::Matrix3d hat(const Eigen::Vector3d &w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

// Log of SO(3) as a rotation vector, through the quaternion (stable up to and at angle pi).
inline Eigen::Vector3d so3_log(const Eigen::Matrix3d &r) {
  Eigen::AngleAxisd aa{Eigen::Quaterniond(r).normalized()};
  return aa.angle() * aa.axis();
}

// Log of SE(3) in lgekf's tangent order [rho; phi]: Exp([rho; phi]) = (Exp(phi), V(phi)·rho),
// V the left Jacobian of SO(3), so rho = V(phi)^-1 · t.
inline Eigen::Matrix<double, 6, 1> se3_log(const Eigen::Matrix3d &r, const Eigen::Vector3d &t) {
  Eigen::Vector3d phi = so3_log(r);
  double th = phi.norm();
  Eigen::Matrix3d W = hat(phi);
  // V^-1 = I - W/2 + c·W², c = 1/th² - (1 + cos th)/(2 th sin th); series 1/12 + th²/720 near 0.
  double c = th < 1e-4 ? 1.0 / 12.0 + th * th / 720.0
                       : 1.0 / (th * th) - (1.0 + std::cos(th)) / (2.0 * th * std::sin(th));
  Eigen::Matrix3d Vinv = Eigen::Matrix3d::Identity() - 0.5 * W + c * W * W;
  Eigen::Matrix<double, 6, 1> out;
  out << Vinv * t, phi;
  return out;
}

// D_F = ||I - Ra^T Rb||_F (paper eq. 33).
inline double frobenius_error(const Eigen::Matrix3d &ra, const Eigen::Matrix3d &rb) {
  return (Eigen::Matrix3d::Identity() - ra.transpose() * rb).norm();
}

// Row-major 3x3 from lgekf (9 doubles).
inline Eigen::Matrix3d rotation_rowmajor(const double *r) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) m(i, k) = r[3 * i + k];
  return m;
}

}  // namespace lgx
