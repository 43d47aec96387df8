// euler_ekf_kdl: lgekf's LG-EKF and Euler EKF beside an Euler-angle EKF written here in C++ on
// Eigen with KDL kinematics (the kind of filter an existing mocap tool has).
//
//   euler_ekf_kdl gimbal   gimbal.urdf   gimbal_markers.json     # DESIGN §5.1, 100 Hz, no noise
//   euler_ekf_kdl fullbody human48.urdf  human48_markers.json    # 48-dof human + 3P3R base, 1 mm noise
//
// The three filters see the same marker frames and start from the same state:
//   - "C++ EKF (KDL)": this file. State (q, q̇, q̈) in KDL's joint order; the constant-acceleration
//     model and white-jerk noise of lgekf (paper eqs. 6-8 with only SO(2)/R factors); marker
//     positions from KDL::TreeFkSolverPos_recursive, the marker Jacobian from
//     KDL::TreeJntToJacSolver (one fixed KDL segment per marker); the textbook update
//     K = P Hᵀ (H P Hᵀ + R)⁻¹ with a Cholesky factor of the innovation covariance.
//   - "lgekf Euler": lgekf_create with LGEKF_REPRESENTATION_EULER (revolute triples as angles).
//   - "lgekf Lie": lgekf_create with LGEKF_REPRESENTATION_LIE (SO(3) joints, SE(3) base).
// The two lgekf filters run with the chi-square gate off (gate_chi2 = INFINITY), one marker
// iteration and fixed noise (adapt_noise = 0), which is the plain EKF the C++ one implements.
//
// Printed: max and RMS D_F = ||I - R_e^T R_gt||_F per 3-dof joint, marker MAE (estimated vs true
// noise-free markers, mm), µs per frame (predict + marker update), and the largest difference
// between the C++ EKF's and lgekf Euler's joint coordinates. Asserted (exit status 1 otherwise):
// lgekf Euler tracks the C++ EKF within 1e-6 rad (and 1e-6 m); in the gimbal scenario the LG-EKF's
// max D_F is at most 1e-3 and at most a tenth of each Euler filter's; in the full-body run the
// three filters' marker MAE is below 2 mm. A second table gives D_F inside the gimbal-lock region
// (true middle Euler angle within 9° of ±90°), which both shoulders of the full-body run cross.
#include "lgekf_kdl.hpp"

#include <kdl/jacobian.hpp>
#include <kdl/treefksolverpos_recursive.hpp>
#include <kdl/treejnttojacsolver.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <iostream>
#include <limits>
#include <random>

namespace {

constexpr double kPi = 3.14159265358979323846;
// A joint is in its gimbal-lock region when its true middle Euler angle is within 9° of ±90°.
constexpr double kLockRegion = (90.0 - 9.0) * kPi / 180.0;

// --- the C++ Euler-angle EKF ------------------------------------------------------------------

// An EKF on x = [q; q̇; q̈] (p joint coordinates each, KDL order), constant acceleration driven by
// white jerk, marker measurements from KDL.
class EulerEkf {
 public:
  // `jerk`: white-jerk intensity per coordinate, (rad/s³)²·s or (m/s³)²·s.
  EulerEkf(const KDL::Tree &tree, std::vector<std::string> marker_segments, Eigen::VectorXd jerk,
           double marker_std)
      : tree_(tree),
        fk_(tree_),
        jac_solver_(tree_),
        segments_(std::move(marker_segments)),
        jerk_(std::move(jerk)),
        sigma2_(marker_std * marker_std),
        p_(tree_.getNrOfJoints()),
        x_(Eigen::VectorXd::Zero(3 * p_)),
        P_(Eigen::MatrixXd::Identity(3 * p_, 3 * p_)),
        q_(p_),
        jac_(p_) {}

  void set_state(const Eigen::VectorXd &x, const Eigen::MatrixXd &P) {
    x_ = x;
    P_ = P;
  }
  Eigen::VectorXd position() const { return x_.head(p_); }

  // x ← F x, P ← F P Fᵀ + Q with F = [[I, dt, dt²/2], [0, I, dt], [0, 0, I]] per coordinate (as
  // block row and column operations) and Q the white-jerk covariance, then lgekf's diagonal
  // loading.
  void predict(double dt) {
    const Eigen::Index p = static_cast<Eigen::Index>(p_);
    const double h = 0.5 * dt * dt;
    P_.topRows(p) += dt * P_.middleRows(p, p) + h * P_.bottomRows(p);
    P_.middleRows(p, p) += dt * P_.bottomRows(p);
    P_.leftCols(p) += dt * P_.middleCols(p, p) + h * P_.rightCols(p);
    P_.middleCols(p, p) += dt * P_.rightCols(p);
    const double dt2 = dt * dt, dt3 = dt2 * dt, dt4 = dt3 * dt, dt5 = dt4 * dt;
    for (Eigen::Index i = 0; i < p; ++i) {
      const double qj = jerk_[i];
      const Eigen::Index a = i, b = p + i, c = 2 * p + i;
      P_(a, a) += qj * dt5 / 20.0;
      P_(a, b) += qj * dt4 / 8.0;
      P_(b, a) += qj * dt4 / 8.0;
      P_(a, c) += qj * dt3 / 6.0;
      P_(c, a) += qj * dt3 / 6.0;
      P_(b, b) += qj * dt3 / 3.0;
      P_(b, c) += qj * dt2 / 2.0;
      P_(c, b) += qj * dt2 / 2.0;
      P_(c, c) += qj * dt;
    }
    // lgekf's diagonal loading of every prediction (eq. V2, DIAGONAL_LOADING): P_ii *= 1 + 1e-7.
    P_.diagonal() *= 1.0 + 1e-7;
    symmetrize();
    x_.head(p) += dt * x_.segment(p, p) + h * x_.tail(p);
    x_.segment(p, p) += dt * x_.tail(p);
  }

  // One EKF update with the world positions of every marker (3 per marker, NaN = occluded).
  void update(const Eigen::VectorXd &z) {
    const Eigen::Index p = static_cast<Eigen::Index>(p_);
    const Eigen::Index m = static_cast<Eigen::Index>(segments_.size());
    q_.data = x_.head(p);
    H_.resize(3 * m, p);
    y_.resize(3 * m);
    Eigen::Index rows = 0;
    for (Eigen::Index i = 0; i < m; ++i) {
      const Eigen::Vector3d zi = z.segment<3>(3 * i);
      if (zi.hasNaN()) continue;
      KDL::Frame f;
      if (fk_.JntToCart(q_, f, segments_[i]) < 0 || jac_solver_.JntToJac(q_, jac_, segments_[i]) < 0)
        throw std::runtime_error("KDL failed on " + segments_[i]);
      // TreeJntToJacSolver: reference point at the segment's origin (the marker), base frame.
      H_.middleRows(rows, 3) = jac_.data.topRows(3);
      y_.segment<3>(rows) = zi - lgx::vector(f.p);
      rows += 3;
    }
    if (rows == 0) return;
    const auto H = H_.topRows(rows);
    PHt_.noalias() = P_.leftCols(p) * H.transpose();  // P Hᵀ (H has position columns only)
    S_.noalias() = H * PHt_.topRows(p);
    S_.diagonal().array() += sigma2_;
    Eigen::LLT<Eigen::MatrixXd> llt(S_);
    if (llt.info() != Eigen::Success) throw std::runtime_error("innovation covariance not SPD");
    K_ = llt.solve(PHt_.transpose()).transpose();  // K = P Hᵀ S⁻¹
    x_.noalias() += K_ * y_.head(rows);
    P_.noalias() -= K_ * PHt_.transpose();
    symmetrize();
  }

  // World positions of all markers at the current mean.
  std::vector<Eigen::Vector3d> markers() {
    q_.data = x_.head(p_);
    std::vector<Eigen::Vector3d> out;
    for (const std::string &s : segments_) {
      KDL::Frame f;
      fk_.JntToCart(q_, f, s);
      out.push_back(lgx::vector(f.p));
    }
    return out;
  }

 private:
  void symmetrize() { P_ = 0.5 * (P_ + P_.transpose()).eval(); }

  const KDL::Tree &tree_;
  KDL::TreeFkSolverPos_recursive fk_;
  KDL::TreeJntToJacSolver jac_solver_;
  std::vector<std::string> segments_;
  Eigen::VectorXd jerk_;
  double sigma2_;
  size_t p_;
  Eigen::VectorXd x_;
  Eigen::MatrixXd P_;
  // workspace
  KDL::JntArray q_;
  KDL::Jacobian jac_;
  Eigen::MatrixXd H_, PHt_, S_, K_;
  Eigen::VectorXd y_;
};

// --- scenarios --------------------------------------------------------------------------------

double quintic(double tau) {
  double t = std::clamp(tau, 0.0, 1.0);
  return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
}

Eigen::Matrix3d rot(int axis, double angle) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::Unit(axis)).toRotationMatrix();
}

// Angles (a, b, c) with R = Rx(a)·Ry(b)·Rz(c) (the URDF triples' order); at the singularity
// (b = ±pi/2) c = 0.
Eigen::Vector3d euler_xyz(const Eigen::Matrix3d &R) {
  double b = std::asin(std::clamp(R(0, 2), -1.0, 1.0));
  if (std::cos(b) > 1e-6) return {std::atan2(-R(1, 2), R(2, 2)), b, std::atan2(-R(0, 1), R(0, 0))};
  return {std::atan2(R(2, 1), R(1, 1)), b, 0.0};
}

using Truth = std::function<void(double t, const std::map<std::string, lgx::KdlJoint> &,
                                 KDL::JntArray &q)>;

struct Scenario {
  std::string title;
  std::string urdf, layout;
  double dt = 0.01;
  int frames = 200;
  double noise = 0.0;  // marker noise σ added to the true positions (m)
  unsigned long seed = 1;
  lgekf_config cfg{};
  Truth truth;
  bool gimbal = false;
};

void set_triple(const std::map<std::string, lgx::KdlJoint> &kdl, KDL::JntArray &q,
                const std::string &prefix, const Eigen::Matrix3d &R) {
  const Eigen::Vector3d e = euler_xyz(R);
  const Eigen::Matrix3d back = rot(0, e[0]) * rot(1, e[1]) * rot(2, e[2]);
  if ((back - R).norm() > 1e-9) throw std::runtime_error("Euler decomposition failed for " + prefix);
  q(kdl.at(prefix + "_rotx").q_nr) = e[0];
  q(kdl.at(prefix + "_roty").q_nr) = e[1];
  q(kdl.at(prefix + "_rotz").q_nr) = e[2];
}

// DESIGN §5.1: quintic 0 → pi/2 about world y in 1 s, then 0 → pi/2 about world z in 1 s.
Scenario gimbal_scenario(const std::string &urdf, const std::string &layout) {
  Scenario s;
  s.title = "gimbal lock (DESIGN §5.1): one ball joint, 2 markers, 100 Hz, no noise";
  s.urdf = urdf;
  s.layout = layout;
  s.dt = 0.01;
  s.frames = 200;
  LGX_CHECK(lgekf_config_default(&s.cfg));
  s.cfg.marker_std = 1e-4;
  s.cfg.jerk_rotation = 1e4;
  s.cfg.initial_position_std = 1e-3;
  s.cfg.initial_velocity_std = 1e-3;
  s.cfg.initial_acceleration_std = 1e-3;
  s.truth = [](double t, const std::map<std::string, lgx::KdlJoint> &kdl, KDL::JntArray &q) {
    const Eigen::Matrix3d R = rot(2, 0.5 * kPi * quintic(t - 1.0)) * rot(1, 0.5 * kPi * quintic(t));
    set_triple(kdl, q, "ball", R);
  };
  s.gimbal = true;
  return s;
}

// The URDF with a free base above its root link: three prismatic joints (x, y, z) and three
// revolute ones (x, y, z) from a new root link `world`, as an Euler-angle tool models it.
std::string with_base(const std::string &urdf, const std::string &root) {
  size_t robot = urdf.find("<robot");
  size_t close = robot == std::string::npos ? robot : urdf.find('>', robot);
  if (close == std::string::npos) throw std::runtime_error("no <robot> element");
  std::string base = "\n<link name=\"world\"/>\n";
  const char *names[6] = {"base_px", "base_py", "base_pz", "base_rotx", "base_roty", "base_rotz"};
  const char *axes[3] = {"1 0 0", "0 1 0", "0 0 1"};
  for (int k = 0; k < 5; ++k) base += "<link name=\"base_f" + std::to_string(k + 1) + "\"/>\n";
  for (int k = 0; k < 6; ++k) {
    std::string parent = k == 0 ? "world" : "base_f" + std::to_string(k);
    std::string child = k == 5 ? root : "base_f" + std::to_string(k + 1);
    base += std::string("<joint name=\"") + names[k] + "\" type=\"" +
            (k < 3 ? "prismatic" : "continuous") + "\"><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>" +
            "<axis xyz=\"" + axes[k % 3] + "\"/>" +
            (k < 3 ? "<limit lower=\"-10\" upper=\"10\" effort=\"1\" velocity=\"1\"/>" : "") +
            "<parent link=\"" + parent + "\"/><child link=\"" + child + "\"/></joint>\n";
  }
  return urdf.substr(0, close + 1) + base + urdf.substr(close + 1);
}

// The 48-dof human on a 3P3R base: both shoulders from arms down through 90° abduction composed
// with 90° of flexion about the lateral axis, which ends on the singularity of the URDF's XYZ
// shoulder triple (middle angle -90°), then 60° about the vertical; every other joint and the base
// move smoothly from rest (A·(1 − cos ωt)), 3 s at 100 Hz, 1 mm marker noise.
Scenario fullbody_scenario(const std::string &human_urdf, const std::string &layout) {
  Scenario s;
  s.title = "full body: 48-dof human + 3P3R base (54 dof), 100 Hz, 3 s, 1 mm marker noise";
  lgx::Model plain = lgx::load_model(human_urdf, "", LGEKF_MODEL_NO_FUSION);
  const lgx::ModelInfo info = lgx::model_info(plain.get());
  s.urdf = with_base(human_urdf, info.links[0]);
  s.layout = layout;
  s.dt = 0.01;
  s.frames = 300;
  s.noise = 1e-3;
  LGX_CHECK(lgekf_config_default(&s.cfg));
  s.cfg.marker_std = 1e-3;
  s.cfg.initial_position_std = 1e-2;
  s.cfg.initial_velocity_std = 1e-1;
  s.cfg.initial_acceleration_std = 1.0;
  // Each other joint: amplitude and rate from its name (deterministic), signed into its range.
  std::vector<std::pair<std::string, std::pair<double, double>>> waves;
  for (size_t i = 0; i < info.joints.size(); ++i) {
    const lgx::Joint &j = info.joints[i];
    if (j.dof != 1 || j.name.find("Shoulder_rot") != std::string::npos) continue;
    double amp = 0.1 + 0.05 * static_cast<double>(i % 4);
    if (j.name.find("Knee") != std::string::npos || j.name.find("Elbow") != std::string::npos) amp *= 3;
    if (j.name.find("jLeftElbow_rotz") != std::string::npos || j.name.find("jLeftKnee_rotz") != std::string::npos)
      amp = -amp;
    double omega = 2.0 * kPi * (0.3 + 0.1 * static_cast<double>(i % 5));
    waves.push_back({j.name, {amp, omega}});
  }
  s.truth = [waves](double t, const std::map<std::string, lgx::KdlJoint> &kdl, KDL::JntArray &q) {
    for (const auto &w : waves) q(kdl.at(w.first).q_nr) = w.second.first * (1.0 - std::cos(w.second.second * t));
    q(kdl.at("base_px").q_nr) = 0.4 * (1.0 - std::cos(kPi * t / 3.0));
    q(kdl.at("base_py").q_nr) = 0.1 * (1.0 - std::cos(kPi * t / 1.5));
    q(kdl.at("base_pz").q_nr) = 1.0 + 0.03 * (1.0 - std::cos(2.0 * kPi * t));
    q(kdl.at("base_rotx").q_nr) = 0.05 * (1.0 - std::cos(2.0 * kPi * t / 1.5));
    q(kdl.at("base_roty").q_nr) = -0.08 * (1.0 - std::cos(2.0 * kPi * t / 2.0));
    q(kdl.at("base_rotz").q_nr) = 0.3 * (1.0 - std::cos(kPi * t / 3.0));
    const double s1 = quintic(t / 1.5), s2 = quintic((t - 1.5) / 1.5);
    const double abduction = 0.5 * kPi * (1.0 - s1), flexion = -0.5 * kPi * s1, turn = kPi / 3.0 * s2;
    set_triple(kdl, q, "jRightShoulder", rot(2, turn) * rot(1, flexion) * rot(0, abduction));
    set_triple(kdl, q, "jLeftShoulder", rot(2, -turn) * rot(1, flexion) * rot(0, -abduction));
  };
  return s;
}

// --- running the three filters ----------------------------------------------------------------

struct JointError {
  std::string name;
  double max = 0.0, sum2 = 0.0;
  // Frames where the true middle Euler angle is within 9° of ±90° (the gimbal-lock region).
  double lock_max = 0.0, lock_sum2 = 0.0;
  int lock_frames = 0;
};

struct FilterResult {
  std::string name;
  std::vector<JointError> joints;
  double marker_error_sum = 0.0, seconds = 0.0;
  size_t marker_count = 0;
};

// Relative rotation parent_R_child of the links of every 3-dof joint, from a map of world poses.
template <class PoseOf>
std::vector<Eigen::Matrix3d> joint_rotations(const std::vector<std::pair<std::string, std::string>> &links,
                                             PoseOf pose_of) {
  std::vector<Eigen::Matrix3d> out;
  for (const auto &pc : links) out.push_back(pose_of(pc.first).transpose() * pose_of(pc.second));
  return out;
}

// World rotations of every link of an lgekf filter's model at its current mean.
std::map<std::string, Eigen::Matrix3d> lgekf_link_rotations(lgekf_filter *f, const lgx::ModelInfo &info) {
  std::vector<double> q(info.dof), w(info.dof), a(info.dof), T(16 * info.links.size());
  LGX_CHECK(lgekf_get_state(f, q.data(), q.size(), w.data(), w.size(), a.data(), a.size()));
  lgx::Model m = lgx::filter_model(f);
  LGX_CHECK(lgekf_model_forward_kinematics(m.get(), q.data(), q.size(), T.data(), T.size()));
  std::map<std::string, Eigen::Matrix3d> out;
  for (size_t l = 0; l < info.links.size(); ++l) {
    const double *t = &T[16 * l];
    Eigen::Matrix3d r;
    r << t[0], t[1], t[2], t[4], t[5], t[6], t[8], t[9], t[10];
    out[info.links[l]] = r;
  }
  return out;
}

int run(const Scenario &sc) {
  // lgekf: the Lie form (revolute triples fused into SO(3), the 3P3R base into SE(3)).
  lgx::Model lie_model = lgx::load_model(sc.urdf, sc.layout, 0);
  const lgx::ModelInfo lie_info = lgx::model_info(lie_model.get());
  lgekf_config cfg = sc.cfg;
  cfg.gate_chi2 = std::numeric_limits<double>::infinity();
  cfg.marker_iterations = 1;
  cfg.marker_update = LGEKF_MARKER_UPDATE_EKF;
  cfg.adapt_noise = 0;  // the C++ EKF keeps its noise fixed
  cfg.estimate_gyro_bias = 0;  // markers only: the state is [q; q'; q''] as in the C++ EKF
  // White jerk on every dof (eqs. 7-8) as in the C++ EKF, also on the base translation.
  cfg.base_accel_time_constant = std::numeric_limits<double>::infinity();
  cfg.base_velocity_time_constant = std::numeric_limits<double>::infinity();
  lgekf_config cfg_euler = cfg, cfg_lie = cfg;
  cfg_euler.representation = LGEKF_REPRESENTATION_EULER;
  cfg_lie.representation = LGEKF_REPRESENTATION_LIE;
  lgx::Filter f_euler = lgx::create_filter(lie_model.get(), cfg_euler);
  lgx::Filter f_lie = lgx::create_filter(lie_model.get(), cfg_lie);
  lgx::Model euler_model = lgx::filter_model(f_euler.get());
  const lgx::ModelInfo euler_info = lgx::model_info(euler_model.get());

  // KDL: the same URDF with the markers as fixed segments.
  KDL::Tree tree = lgx::kdl_tree_with_markers(sc.urdf, lie_info);
  const auto kdl = lgx::kdl_joints(tree);
  const std::vector<unsigned> index = lgx::kdl_index_of_offsets(euler_info, kdl);  // lgekf Euler offset -> KDL
  const size_t p = euler_info.dof, m = lie_info.markers.size();
  KDL::TreeFkSolverPos_recursive fk(tree);
  std::vector<std::string> segments;
  for (const lgx::Marker &mk : lie_info.markers) segments.push_back(lgx::marker_segment(mk.name));
  Eigen::VectorXd jerk(p);
  std::vector<bool> prismatic(p);  // by KDL q_nr
  for (const auto &entry : kdl) {
    jerk[entry.second.q_nr] = entry.second.prismatic ? cfg.jerk_translation : cfg.jerk_rotation;
    prismatic[entry.second.q_nr] = entry.second.prismatic;
  }
  EulerEkf cpp(tree, segments, jerk, cfg.marker_std);

  // The 3-dof joints of the Lie form (SO(3) joints and the SE(3) base), by their links.
  std::vector<std::pair<std::string, std::string>> joint_links;
  std::vector<std::string> joint_names;
  for (const lgx::Joint &j : lie_info.joints) {
    if (j.kind != LGEKF_JOINT_SPHERICAL && j.kind != LGEKF_JOINT_FLOATING) continue;
    joint_links.push_back({lie_info.links[j.parent], lie_info.links[j.child]});
    joint_names.push_back(j.kind == LGEKF_JOINT_FLOATING ? j.name + " (rotation)" : j.name);
  }
  size_t rank = 0;

  // Initial state: the truth at t = 0, at rest; the same covariance for all three filters.
  KDL::JntArray q_true(tree.getNrOfJoints());
  sc.truth(0.0, kdl, q_true);
  const size_t n = 3 * p;
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(n));
  x0.head(static_cast<Eigen::Index>(p)) = q_true.data;
  Eigen::VectorXd p0(static_cast<Eigen::Index>(n));
  p0 << Eigen::VectorXd::Constant(static_cast<Eigen::Index>(p), cfg.initial_position_std * cfg.initial_position_std),
      Eigen::VectorXd::Constant(static_cast<Eigen::Index>(p), cfg.initial_velocity_std * cfg.initial_velocity_std),
      Eigen::VectorXd::Constant(static_cast<Eigen::Index>(p), cfg.initial_acceleration_std * cfg.initial_acceleration_std);
  const Eigen::MatrixXd P0 = p0.asDiagonal();
  cpp.set_state(x0, P0);
  std::vector<double> P0_rowmajor(n * n, 0.0), zeros(p, 0.0), q_e(p), q_l(lie_info.dof);
  for (size_t i = 0; i < n; ++i) P0_rowmajor[i * n + i] = p0[static_cast<Eigen::Index>(i)];
  for (size_t k = 0; k < p; ++k) q_e[k] = q_true(index[k]);
  LGX_CHECK(lgekf_set_state(f_euler.get(), q_e.data(), p, zeros.data(), p, zeros.data(), p,
                            P0_rowmajor.data(), n * n));
  {
    // The Lie filter's coordinates of the same pose: rotation vectors of the joint rotations the
    // Euler filter reports, the base's SE(3) log from its rotation and its translation (the
    // prismatic coordinates: the base joint has an identity origin), revolute angles by name.
    size_t n_lie = 0;
    LGX_CHECK(lgekf_model_lie_joint_count(euler_model.get(), &n_lie));
    std::vector<double> R(9 * n_lie);
    LGX_CHECK(lgekf_get_joint_rotations(f_euler.get(), R.data(), R.size()));
    for (size_t i = 0; i < n_lie; ++i) {
      const char *name = nullptr;
      LGX_CHECK(lgekf_model_lie_joint_name(euler_model.get(), i, &name));
      const lgx::Joint &j = lie_info.joints[lie_info.joint(name)];
      const Eigen::Matrix3d r = lgx::rotation_rowmajor(&R[9 * i]);
      if (j.kind == LGEKF_JOINT_SPHERICAL) {
        const Eigen::Vector3d w = lgx::so3_log(r);
        for (int k = 0; k < 3; ++k) q_l[j.offset + k] = w[k];
      } else if (j.kind == LGEKF_JOINT_FLOATING) {
        const Eigen::Vector3d t(q_true(kdl.at("base_px").q_nr), q_true(kdl.at("base_py").q_nr),
                                q_true(kdl.at("base_pz").q_nr));
        const Eigen::Matrix<double, 6, 1> xi = lgx::se3_log(r, t);
        for (int k = 0; k < 6; ++k) q_l[j.offset + k] = xi[k];
      } else if (j.dof == 1) {
        q_l[j.offset] = q_true(kdl.at(j.name).q_nr);
      }
    }
    std::vector<double> zl(lie_info.dof, 0.0);
    const size_t nl = 3 * lie_info.dof;
    std::vector<double> P0l(nl * nl, 0.0);
    for (size_t i = 0; i < nl; ++i) P0l[i * nl + i] = p0[static_cast<Eigen::Index>(i / lie_info.dof * p)];
    LGX_CHECK(lgekf_set_state(f_lie.get(), q_l.data(), q_l.size(), zl.data(), zl.size(), zl.data(),
                              zl.size(), P0l.data(), P0l.size()));
    LGX_CHECK(lgekf_model_observability(lie_model.get(), q_l.data(), q_l.size(), nullptr, 0, &rank,
                                        nullptr, 0, nullptr, 0, nullptr, 0));
  }

  std::printf("euler_ekf_kdl: %s\n", sc.title.c_str());
  std::printf("  KDL: %u joints; lgekf Euler form %zu dof, Lie form %zu dof (%zu joints, %zu of "
              "them 3-dof); %zu markers, observability rank %zu/%zu at the start\n",
              tree.getNrOfJoints(), p, lie_info.dof, lie_info.joints.size(), joint_names.size(), m,
              rank, lie_info.dof);
  std::printf("  settings (all three filters): marker σ %.1e m, white jerk %.0e rot / %.0e trans, "
              "initial σ %.0e / %.0e / %.0e, no gate, %d frames at %.0f Hz\n",
              cfg.marker_std, cfg.jerk_rotation, cfg.jerk_translation, cfg.initial_position_std,
              cfg.initial_velocity_std, cfg.initial_acceleration_std, sc.frames, 1.0 / sc.dt);

  std::vector<FilterResult> results(3);
  results[0].name = "C++ EKF (KDL)";
  results[1].name = "lgekf Euler";
  results[2].name = "lgekf Lie";
  for (auto &r : results)
    for (const std::string &j : joint_names) r.joints.push_back({j, 0.0, 0.0});

  std::mt19937_64 rng(sc.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  Eigen::VectorXd z(static_cast<Eigen::Index>(3 * m));
  std::vector<Eigen::Vector3d> z_true(m);
  std::vector<double> qe(p), we(p), ae(p), est(3 * m);
  double max_dq_rot = 0.0, max_dq_trans = 0.0;
  int first_diverge = -1;
  using clock = std::chrono::steady_clock;
  for (int k = 1; k <= sc.frames; ++k) {
    const double t = k * sc.dt;
    sc.truth(t, kdl, q_true);
    for (size_t i = 0; i < m; ++i) {
      KDL::Frame f;
      fk.JntToCart(q_true, f, segments[i]);
      z_true[i] = lgx::vector(f.p);
      for (int r = 0; r < 3; ++r)
        z[static_cast<Eigen::Index>(3 * i + r)] = z_true[i][r] + (sc.noise > 0.0 ? sc.noise * noise(rng) : 0.0);
    }
    auto t0 = clock::now();
    cpp.predict(sc.dt);
    cpp.update(z);
    auto t1 = clock::now();
    LGX_CHECK(lgekf_predict(f_euler.get(), sc.dt));
    LGX_CHECK(lgekf_update_markers(f_euler.get(), z.data(), 3 * m, nullptr));
    auto t2 = clock::now();
    LGX_CHECK(lgekf_predict(f_lie.get(), sc.dt));
    LGX_CHECK(lgekf_update_markers(f_lie.get(), z.data(), 3 * m, nullptr));
    auto t3 = clock::now();
    results[0].seconds += std::chrono::duration<double>(t1 - t0).count();
    results[1].seconds += std::chrono::duration<double>(t2 - t1).count();
    results[2].seconds += std::chrono::duration<double>(t3 - t2).count();

    // Two implementations of one filter: joint coordinates side by side (angles modulo 2 pi).
    const Eigen::VectorXd qc = cpp.position();
    LGX_CHECK(lgekf_get_state(f_euler.get(), qe.data(), p, we.data(), p, ae.data(), p));
    for (size_t i = 0; i < p; ++i) {
      const unsigned c = index[i];
      double d = qe[i] - qc[c];
      if (prismatic[c]) {
        max_dq_trans = std::max(max_dq_trans, std::abs(d));
      } else {
        d = std::remainder(d, 2.0 * kPi);
        max_dq_rot = std::max(max_dq_rot, std::abs(d));
      }
      if (first_diverge < 0 && std::abs(d) > 1e-6) first_diverge = k;
    }

    // Errors against the truth.
    KDL::JntArray qcj(tree.getNrOfJoints());
    qcj.data = qc;
    auto kdl_pose = [&](const KDL::JntArray &q) {
      return [&, qq = q](const std::string &link) {
        KDL::Frame f;
        fk.JntToCart(qq, f, link);
        return lgx::rotation(f.M);
      };
    };
    const auto truth_R = joint_rotations(joint_links, kdl_pose(q_true));
    std::vector<std::vector<Eigen::Matrix3d>> est_R(3);
    est_R[0] = joint_rotations(joint_links, kdl_pose(qcj));
    const auto euler_links = lgekf_link_rotations(f_euler.get(), euler_info);
    const auto lie_links = lgekf_link_rotations(f_lie.get(), lie_info);
    est_R[1] = joint_rotations(joint_links, [&](const std::string &l) { return euler_links.at(l); });
    est_R[2] = joint_rotations(joint_links, [&](const std::string &l) { return lie_links.at(l); });
    std::vector<std::vector<Eigen::Vector3d>> est_markers(3);
    est_markers[0] = cpp.markers();
    for (int fi = 1; fi <= 2; ++fi) {
      LGX_CHECK(lgekf_get_predicted_markers(fi == 1 ? f_euler.get() : f_lie.get(), est.data(), est.size()));
      for (size_t i = 0; i < m; ++i) est_markers[fi].emplace_back(est[3 * i], est[3 * i + 1], est[3 * i + 2]);
    }
    for (int fi = 0; fi < 3; ++fi) {
      for (size_t j = 0; j < joint_links.size(); ++j) {
        const double df = lgx::frobenius_error(est_R[fi][j], truth_R[j]);
        JointError &e = results[fi].joints[j];
        e.max = std::max(e.max, df);
        e.sum2 += df * df;
        if (std::abs(euler_xyz(truth_R[j])[1]) >= kLockRegion) {
          e.lock_max = std::max(e.lock_max, df);
          e.lock_sum2 += df * df;
          e.lock_frames += 1;
        }
      }
      for (size_t i = 0; i < m; ++i) results[fi].marker_error_sum += (est_markers[fi][i] - z_true[i]).norm();
      results[fi].marker_count += m;
    }
  }

  // The table.
  std::printf("\n| joint | %s max / RMS D_F | %s max / RMS D_F | %s max / RMS D_F |\n|---|---|---|---|\n",
              results[0].name.c_str(), results[1].name.c_str(), results[2].name.c_str());
  for (size_t j = 0; j < joint_names.size(); ++j) {
    std::printf("| %s |", joint_names[j].c_str());
    for (const auto &r : results)
      std::printf(" %.2e / %.2e |", r.joints[j].max, std::sqrt(r.joints[j].sum2 / sc.frames));
    std::printf("\n");
  }
  std::printf("| marker MAE (mm) |");
  for (const auto &r : results) std::printf(" %.4f |", 1e3 * r.marker_error_sum / r.marker_count);
  std::printf("\n| µs per frame |");
  for (const auto &r : results) std::printf(" %.1f |", 1e6 * r.seconds / sc.frames);
  std::printf("\n\n");
  bool any_lock = false;
  for (size_t j = 0; j < joint_names.size(); ++j) any_lock = any_lock || results[0].joints[j].lock_frames > 0;
  if (any_lock) {
    std::printf("Inside the gimbal-lock region (true middle Euler angle within 9° of ±90°):\n\n"
                "| joint | frames | %s max / RMS D_F | %s max / RMS D_F | %s max / RMS D_F |\n"
                "|---|---|---|---|---|\n",
                results[0].name.c_str(), results[1].name.c_str(), results[2].name.c_str());
    for (size_t j = 0; j < joint_names.size(); ++j) {
      const int frames = results[0].joints[j].lock_frames;
      if (frames == 0) continue;
      std::printf("| %s | %d |", joint_names[j].c_str(), frames);
      for (const auto &r : results)
        std::printf(" %.2e / %.2e |", r.joints[j].lock_max, std::sqrt(r.joints[j].lock_sum2 / frames));
      std::printf("\n");
    }
    std::printf("\n");
  }

  bool ok = true;
  auto expect = [&](bool cond, const std::string &what) {
    std::printf("  %s %s\n", cond ? "ok  " : "FAIL", what.c_str());
    ok = ok && cond;
  };
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "lgekf Euler tracks the C++ EKF: max |Δq| %.2e rad, %.2e m over %d frames (bound 1e-6)%s",
                max_dq_rot, max_dq_trans, sc.frames,
                first_diverge > 0 ? (" — first above at frame " + std::to_string(first_diverge)).c_str() : "");
  expect(max_dq_rot <= 1e-6 && max_dq_trans <= 1e-6, buf);
  auto max_of = [&](const FilterResult &r, const std::vector<std::string> &names) {
    double v = 0.0;
    for (size_t j = 0; j < joint_names.size(); ++j)
      if (names.empty() || std::find(names.begin(), names.end(), joint_names[j]) != names.end())
        v = std::max(v, r.joints[j].max);
    return v;
  };
  if (sc.gimbal) {
    const double lie = max_of(results[2], {}), e_cpp = max_of(results[0], {}), e_lg = max_of(results[1], {});
    std::snprintf(buf, sizeof buf,
                  "gimbal lock: LG-EKF max D_F %.2e <= 1e-3 and <= 1/10 of the Euler filters' (C++ %.2e, lgekf %.2e; ratio %.0f)",
                  lie, e_cpp, e_lg, std::min(e_cpp, e_lg) / lie);
    expect(lie <= 1e-3 && 10.0 * lie <= e_cpp && 10.0 * lie <= e_lg, buf);
  } else {
    // With 1 mm noise the shoulders' errors at the lock are dominated by the noise (see the table
    // above: the LG-EKF's RMS D_F there is lower on most noise seeds, not on all), so the full-body
    // run asserts agreement and tracking, not a ranking.
    for (const auto &r : results) {
      const double mae = 1e3 * r.marker_error_sum / r.marker_count;
      std::snprintf(buf, sizeof buf, "%s tracks the markers: MAE %.3f mm < 2 mm", r.name.c_str(), mae);
      expect(mae < 2.0, buf);
    }
  }
  std::printf("euler_ekf_kdl %s: %s\n", sc.gimbal ? "gimbal" : "fullbody", ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char **argv) {
  try {
    const bool seeded = argc == 6 && std::string(argv[4]) == "--seed";
    if ((argc != 4 && !seeded) || (std::string(argv[1]) != "gimbal" && std::string(argv[1]) != "fullbody")) {
      std::fprintf(stderr, "usage: euler_ekf_kdl gimbal|fullbody MODEL.urdf MARKERS.json [--seed S]\n");
      return 2;
    }
    const std::string urdf = lgx::read_file(argv[2]), layout = lgx::read_file(argv[3]);
    Scenario sc = std::string(argv[1]) == "gimbal" ? gimbal_scenario(urdf, layout)
                                                   : fullbody_scenario(urdf, layout);
    if (seeded) sc.seed = std::stoul(argv[5]);
    return run(sc);
  } catch (const std::exception &e) {
    std::fprintf(stderr, "euler_ekf_kdl: %s\n", e.what());
    return 2;
  }
}
