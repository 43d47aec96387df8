/*
 * Tests of the lgekf C API: the whole flow on a small arm, the gimbal-lock scenario (DESIGN
 * §5.1) through the C API, and every bad input with its status and the state before/after.
 *
 * Compiled as C11 and (through test_api_cpp.cpp) as C++17 with -Wall -Wextra -Wpedantic
 * -Werror, under AddressSanitizer + UndefinedBehaviorSanitizer, and run under valgrind.
 * Usage: test_api [flow|gimbal|bad_inputs|all]   (default all)
 */
#include "lgekf.h"
#include "lgekf.h" /* twice: the include guard must hold */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int g_checks = 0;
static int g_failures = 0;

#define CHECK(cond)                                                                   \
  do {                                                                                \
    ++g_checks;                                                                       \
    if (!(cond)) {                                                                    \
      ++g_failures;                                                                   \
      fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);        \
    }                                                                                 \
  } while (0)

/* A call that must succeed. */
#define OK(call)                                                                      \
  do {                                                                                \
    lgekf_status s_ = (call);                                                         \
    ++g_checks;                                                                       \
    if (s_ != LGEKF_OK) {                                                             \
      ++g_failures;                                                                   \
      fprintf(stderr, "%s:%d: %s -> %s: %s\n", __FILE__, __LINE__, #call,             \
              lgekf_status_string(s_), lgekf_last_error_message());                   \
    }                                                                                 \
  } while (0)

/* A bad call: asserts its status and a non-empty message, and prints a table row. */
#define BAD(call, expected)                                                           \
  do {                                                                                \
    lgekf_status s_ = (call);                                                         \
    const char *m_ = lgekf_last_error_message();                                      \
    ++g_checks;                                                                       \
    if (s_ != (expected) || m_ == NULL || m_[0] == '\0') {                            \
      ++g_failures;                                                                   \
      fprintf(stderr, "%s:%d: %s -> %s (expected %s): %s\n", __FILE__, __LINE__,      \
              #call, lgekf_status_string(s_), lgekf_status_string(expected),          \
              m_ ? m_ : "(null)");                                                    \
    }                                                                                 \
    printf("| `%s` | %s | %s |\n", #call, lgekf_status_string(s_), m_ ? m_ : "");      \
  } while (0)

static const double PI = 3.14159265358979323846;

/* ---------------------------------------------------------------------------------------- */
/* Models written in the test                                                                */

/* Shoulder SO(3) + elbow SO(2) about y, six markers, one IMU on the forearm. */
static const char *ARM_URDF =
    "<robot name=\"arm\">"
    "  <link name=\"torso\"/><link name=\"upper\"/><link name=\"fore\"/>"
    "  <joint name=\"shoulder\" type=\"spherical\"><origin xyz=\"0 0 0\"/>"
    "    <parent link=\"torso\"/><child link=\"upper\"/></joint>"
    "  <joint name=\"elbow\" type=\"continuous\"><origin xyz=\"0 0 -0.3\"/><axis xyz=\"0 1 0\"/>"
    "    <parent link=\"upper\"/><child link=\"fore\"/></joint>"
    "</robot>";

static const char *ARM_LAYOUT =
    "{\"markers\": ["
    "  {\"name\": \"u1\", \"link\": \"upper\", \"position\": [0.04, 0.0, -0.05]},"
    "  {\"name\": \"u2\", \"link\": \"upper\", \"position\": [0.0, 0.05, -0.15]},"
    "  {\"name\": \"u3\", \"link\": \"upper\", \"position\": [-0.04, 0.0, -0.25]},"
    "  {\"name\": \"f1\", \"link\": \"fore\", \"position\": [0.04, 0.0, -0.05]},"
    "  {\"name\": \"f2\", \"link\": \"fore\", \"position\": [0.0, 0.04, -0.15]},"
    "  {\"name\": \"f3\", \"link\": \"fore\", \"position\": [-0.03, 0.0, -0.28]}],"
    " \"imus\": ["
    "  {\"name\": \"fore_imu\", \"link\": \"fore\", \"position\": [0.0, 0.03, -0.1],"
    "   \"rpy\": [0.0, 0.0, 1.57]}]}";

/* One spherical joint, two markers (DESIGN §5.1). */
static const char *GIMBAL_URDF =
    "<robot name=\"gimbal\"><link name=\"base\"/><link name=\"body\"/>"
    "  <joint name=\"ball\" type=\"spherical\"><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>"
    "    <parent link=\"base\"/><child link=\"body\"/></joint></robot>";

static const char *GIMBAL_LAYOUT =
    "{\"markers\": ["
    "  {\"name\": \"m1\", \"link\": \"body\", \"position\": [0.3, 0.0, 0.1]},"
    "  {\"name\": \"m2\", \"link\": \"body\", \"position\": [0.0, 0.2, 0.25]}]}";

/* ---------------------------------------------------------------------------------------- */
/* Small helpers                                                                             */

enum { MAXN = 32 };

static size_t count_of(lgekf_status (*f)(const lgekf_model *, size_t *), const lgekf_model *m) {
  size_t n = 0;
  OK(f(m, &n));
  return n;
}

/* Everything observable about a filter's state. */
typedef struct snapshot {
  size_t p, n; /* dof and state dimension (3·dof, + 3·imus with the gyroscope bias state) */
  double q[MAXN], omega[MAXN], alpha[MAXN];
  double P[9 * MAXN * MAXN];
} snapshot;

static snapshot *take_snapshot(const lgekf_filter *f) {
  snapshot *s = (snapshot *)calloc(1, sizeof(snapshot));
  size_t n = 0;
  OK(lgekf_filter_dof(f, &s->p));
  OK(lgekf_filter_state_dim(f, &n));
  CHECK(n >= 3 * s->p && n <= 3 * MAXN && s->p <= MAXN);
  s->n = n;
  OK(lgekf_get_state(f, s->q, s->p, s->omega, s->p, s->alpha, s->p));
  OK(lgekf_get_covariance(f, s->P, n * n));
  return s;
}

static int same_snapshot(const snapshot *a, const snapshot *b) {
  size_t n = a->n;
  return a->p == b->p && a->n == b->n && memcmp(a->q, b->q, a->p * sizeof(double)) == 0 &&
         memcmp(a->omega, b->omega, a->p * sizeof(double)) == 0 &&
         memcmp(a->alpha, b->alpha, a->p * sizeof(double)) == 0 &&
         memcmp(a->P, b->P, n * n * sizeof(double)) == 0;
}

/* Row-major 3x3 products. */
static void mat_mul(const double *a, const double *b, double *out) {
  int i, j, k;
  for (i = 0; i < 3; ++i)
    for (j = 0; j < 3; ++j) {
      double s = 0.0;
      for (k = 0; k < 3; ++k) s += a[3 * i + k] * b[3 * k + j];
      out[3 * i + j] = s;
    }
}

/* Rotation about a unit world axis by angle (Rodrigues), row-major. */
static void axis_angle(const double axis[3], double angle, double *r) {
  double c = cos(angle), s = sin(angle), t = 1.0 - c;
  double x = axis[0], y = axis[1], z = axis[2];
  r[0] = c + x * x * t;     r[1] = x * y * t - z * s; r[2] = x * z * t + y * s;
  r[3] = y * x * t + z * s; r[4] = c + y * y * t;     r[5] = y * z * t - x * s;
  r[6] = z * x * t - y * s; r[7] = z * y * t + x * s; r[8] = c + z * z * t;
}

/* D_F = ||I - Ra^T Rb||_F (paper eq. 33). */
static double frobenius_error(const double *ra, const double *rb) {
  double s = 0.0;
  int i, j, k;
  for (i = 0; i < 3; ++i)
    for (j = 0; j < 3; ++j) {
      double v = (i == j) ? 1.0 : 0.0;
      for (k = 0; k < 3; ++k) v -= ra[3 * k + i] * rb[3 * k + j];
      s += v * v;
    }
  return sqrt(s);
}

static double quintic(double tau) {
  double t = tau < 0.0 ? 0.0 : (tau > 1.0 ? 1.0 : tau);
  return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
}

static lgekf_model *load(const char *urdf, const char *layout, uint32_t flags) {
  lgekf_model *m = NULL;
  OK(lgekf_model_from_urdf_string(urdf, layout, flags, &m));
  return m;
}

/* ---------------------------------------------------------------------------------------- */
/* The whole flow on the arm                                                                 */

static void test_flow(void) {
  lgekf_model *model = load(ARM_URDF, ARM_LAYOUT, 0);
  lgekf_filter *f = NULL;
  lgekf_config cfg;
  size_t dof = 0, nj, nm, ni, nl, nr, i, k, idx = 99, parent = 9, child = 9, used = 0, n = 0;
  int32_t kind = -1, status[MAXN];
  const char *name = NULL;
  double q_true[MAXN] = {0.3, -0.2, 0.5, 0.7}; /* shoulder rotation vector, elbow angle */
  double z[3 * MAXN], pred[3 * MAXN], T[16 * MAXN], R[9 * MAXN], quat[4 * MAXN], nis[MAXN];
  double cov[9 * MAXN * MAXN], sv[MAXN], pos[3];
  uint8_t unobs[MAXN], on_axis[MAXN], suspended = 9;

  CHECK(strcmp(lgekf_version(), LGEKF_VERSION_STRING) == 0);
  CHECK(lgekf_abi_version() == LGEKF_ABI_VERSION);
  CHECK(strcmp(lgekf_status_string(LGEKF_OK), "LGEKF_OK") == 0);
  CHECK(model != NULL);
  if (!model) return;

  OK(lgekf_model_dof(model, &dof));
  CHECK(dof == 4);
  nj = count_of(lgekf_model_joint_count, model);
  nm = count_of(lgekf_model_marker_count, model);
  ni = count_of(lgekf_model_imu_count, model);
  nl = count_of(lgekf_model_link_count, model);
  nr = count_of(lgekf_model_lie_joint_count, model);
  CHECK(nj == 2 && nm == 6 && ni == 1 && nl == 3 && nr == 2);
  OK(lgekf_model_joint_name(model, 0, &name));
  CHECK(name && strcmp(name, "shoulder") == 0);
  OK(lgekf_model_joint_kind(model, 0, &kind));
  CHECK(kind == LGEKF_JOINT_SPHERICAL);
  OK(lgekf_model_joint_kind(model, 1, &kind));
  CHECK(kind == LGEKF_JOINT_REVOLUTE);
  OK(lgekf_model_joint_dof(model, 1, &k));
  CHECK(k == 1);
  OK(lgekf_model_joint_offset(model, 1, &k));
  CHECK(k == 3);
  OK(lgekf_model_joint_links(model, 1, &parent, &child));
  CHECK(parent == 1 && child == 2);
  OK(lgekf_model_joint_index(model, "elbow", &idx));
  CHECK(idx == 1);
  OK(lgekf_model_link_index(model, "fore", &idx));
  CHECK(idx == 2);
  OK(lgekf_model_link_name(model, 0, &name));
  CHECK(name && strcmp(name, "torso") == 0);
  OK(lgekf_model_marker_index(model, "f2", &idx));
  CHECK(idx == 4);
  OK(lgekf_model_marker_name(model, 5, &name));
  CHECK(name && strcmp(name, "f3") == 0);
  OK(lgekf_model_marker_position(model, 4, &k, pos, 3));
  CHECK(k == 2 && pos[0] == 0.0 && pos[1] == 0.04 && pos[2] == -0.15);
  OK(lgekf_model_imu_index(model, "fore_imu", &idx));
  CHECK(idx == 0);
  OK(lgekf_model_imu_name(model, 0, &name));
  CHECK(name && strcmp(name, "fore_imu") == 0);
  OK(lgekf_model_lie_joint_name(model, 1, &name));
  CHECK(name && strcmp(name, "elbow") == 0);
  OK(lgekf_model_representation(model, &kind));
  CHECK(kind == LGEKF_REPRESENTATION_LIE);

  /* Forward kinematics agrees with the marker positions: p_world = world_T_link · p_link. */
  OK(lgekf_model_forward_kinematics(model, q_true, dof, T, 16 * nl));
  OK(lgekf_model_marker_positions(model, q_true, dof, z, 3 * nm));
  for (i = 0; i < nm; ++i) {
    size_t link = 0;
    double local[3], err = 0.0;
    int r;
    OK(lgekf_model_marker_position(model, i, &link, local, 3));
    for (r = 0; r < 3; ++r) {
      const double *t = T + 16 * link + 4 * r;
      double w = t[0] * local[0] + t[1] * local[1] + t[2] * local[2] + t[3];
      err += fabs(w - z[3 * i + (size_t)r]);
    }
    CHECK(err < 1e-12);
  }
  CHECK(T[15] == 1.0 && T[12] == 0.0);

  /* Observability at the truth: full rank, no marker on an axis. */
  OK(lgekf_model_observability(model, q_true, dof, NULL, 0, &k, sv, dof, unobs, nj, on_axis, nm));
  CHECK(k == dof);
  CHECK(sv[0] >= sv[dof - 1] && sv[dof - 1] > 0.0);
  CHECK(unobs[0] == 0 && unobs[1] == 0 && on_axis[0] == 0);
  { /* only the upper-arm markers: the elbow is not seen */
    uint8_t use[6] = {1, 1, 1, 0, 0, 0};
    OK(lgekf_model_observability(model, q_true, dof, use, nm, &k, NULL, 0, unobs, nj, NULL, 0));
    CHECK(k == 3 && unobs[0] == 0 && unobs[1] == 1);
  }
  { /* markers + IMU: all seen; the forearm IMU alone at rest cannot see the heading */
    uint8_t none[6] = {0, 0, 0, 0, 0, 0};
    size_t state_rank = 0, needed = 0;
    char text[512], tiny[4] = {'x', 'x', 'x', 'x'};
    OK(lgekf_model_sensor_observability(model, q_true, dof, NULL, 0, NULL, 0, NULL, 0, NULL, 0,
                                        NULL, 0, &k, &state_rank, NULL, 0, NULL, 0, NULL, 0,
                                        &needed));
    CHECK(k == dof && state_rank == 3 * dof && needed == 1);
    OK(lgekf_model_sensor_observability(model, q_true, dof, NULL, 0, NULL, 0, none, nm, NULL, 0,
                                        NULL, 0, &k, &state_rank, NULL, 0, unobs, nj, NULL, 0,
                                        &needed));
    CHECK(k < dof && needed > 1 && needed <= sizeof text && unobs[0] == 1);
    BAD(lgekf_model_sensor_observability(model, q_true, dof, NULL, 0, NULL, 0, none, nm, NULL, 0,
                                         NULL, 0, &k, &state_rank, NULL, 0, NULL, 0, tiny,
                                         sizeof tiny, &needed),
        LGEKF_SIZE_MISMATCH);
    CHECK(tiny[0] == 'x');
    OK(lgekf_model_sensor_observability(model, q_true, dof, NULL, 0, NULL, 0, none, nm, NULL, 0,
                                        NULL, 0, &k, &state_rank, NULL, 0, NULL, 0, text,
                                        sizeof text, &needed));
    CHECK(strncmp(text, "whole-body heading", 18) == 0 && strlen(text) + 1 == needed);
  }

  /* Track a static pose from the zero pose. */
  OK(lgekf_config_default(&cfg));
  CHECK(cfg.representation == LGEKF_REPRESENTATION_LIE && cfg.marker_std == 0.005);
  CHECK(cfg.gravity[2] == -9.81 && cfg.marker_iterations == 1 && cfg.adapt_noise == 1);
  cfg.marker_std = 1e-3;
  OK(lgekf_create(model, &cfg, &f));
  CHECK(f != NULL);
  if (!f) {
    lgekf_model_destroy(model);
    return;
  }
  for (k = 0; k < 200; ++k) {
    OK(lgekf_predict(f, 0.01));
    OK(lgekf_update_markers(f, z, 3 * nm, &used));
  }
  CHECK(used == nm);
  OK(lgekf_get_predicted_markers(f, pred, 3 * nm));
  {
    double err = 0.0;
    for (i = 0; i < 3 * nm; ++i) err = fmax(err, fabs(pred[i] - z[i]));
    CHECK(err < 1e-6);
    printf("flow: static arm tracked, max marker error %.2e m\n", err);
  }
  {
    double q[MAXN], w[MAXN], a[MAXN], Rt[9];
    OK(lgekf_get_state(f, q, dof, w, dof, a, dof));
    for (i = 0; i < dof; ++i) CHECK(fabs(q[i] - q_true[i]) < 1e-5);
    OK(lgekf_get_velocities(f, w, dof));
    OK(lgekf_get_accelerations(f, a, dof));
    CHECK(fabs(w[0]) < 1e-3 && fabs(a[0]) < 1e-1);
    /* Rotations and quaternions tell the same: R(q) from the quaternion, row-major. */
    OK(lgekf_get_joint_rotations(f, R, 9 * nr));
    OK(lgekf_get_joint_quaternions(f, quat, 4 * nr));
    {
      double qw = quat[0], qx = quat[1], qy = quat[2], qz = quat[3];
      Rt[0] = 1 - 2 * (qy * qy + qz * qz); Rt[1] = 2 * (qx * qy - qw * qz); Rt[2] = 2 * (qx * qz + qw * qy);
      Rt[3] = 2 * (qx * qy + qw * qz); Rt[4] = 1 - 2 * (qx * qx + qz * qz); Rt[5] = 2 * (qy * qz - qw * qx);
      Rt[6] = 2 * (qx * qz - qw * qy); Rt[7] = 2 * (qy * qz + qw * qx); Rt[8] = 1 - 2 * (qx * qx + qy * qy);
      CHECK(frobenius_error(R, Rt) < 1e-12);
    }
    { /* the elbow rotates about y by q[3]: R[0][2] = sin(q3) in row-major */
      CHECK(fabs(R[9 + 2] - sin(q_true[3])) < 1e-5 && fabs(R[9 + 1]) < 1e-12);
    }
  }
  OK(lgekf_filter_state_dim(f, &n));
  OK(lgekf_get_covariance(f, cov, n * n));
  for (i = 0; i < n; ++i) {
    CHECK(cov[i * n + i] > 0.0);
    for (k = 0; k < n; ++k) CHECK(cov[i * n + k] == cov[k * n + i]);
  }
  OK(lgekf_get_marker_nis(f, nis, nm));
  OK(lgekf_get_marker_status(f, status, nm));
  for (i = 0; i < nm; ++i) CHECK(status[i] == LGEKF_MARKER_USED && isfinite(nis[i]));
  OK(lgekf_get_gate_suspended(f, &suspended));
  CHECK(suspended == 0);

  /* Occlusion: a NaN triple is skipped and reported. */
  pos[0] = z[3];
  z[3] = NAN;
  OK(lgekf_predict(f, 0.01));
  OK(lgekf_update_markers(f, z, 3 * nm, &used));
  CHECK(used == nm - 1);
  OK(lgekf_get_marker_status(f, status, nm));
  OK(lgekf_get_marker_nis(f, nis, nm));
  CHECK(status[1] == LGEKF_MARKER_OCCLUDED && isnan(nis[1]) && status[0] == LGEKF_MARKER_USED);
  z[3] = pos[0];

  /* IMU update: a forearm at rest measures -g in its frame; dropout with NaN. */
  {
    double gyro[3] = {0.0, 0.0, 0.0}, acc[3] = {0.0, 0.0, 9.81}, imu_nis = -1.0;
    OK(lgekf_update_imu(f, gyro, 3, acc, 3, &used));
    CHECK(used == 1);
    OK(lgekf_get_imu_nis(f, &imu_nis));
    CHECK(imu_nis >= 0.0);
    gyro[0] = NAN;
    OK(lgekf_update_imu(f, gyro, 3, acc, 3, &used));
    CHECK(used == 0);
  }

  /* set_state / get_state round trip, with a covariance. */
  {
    double q[MAXN], w[MAXN], a[MAXN], P[9 * MAXN * MAXN];
    double q_set[4] = {0.1, 0.2, -0.3, 0.4}, w_set[4] = {1, 2, 3, 4}, a_set[4] = {-1, -2, -3, -4};
    for (i = 0; i < n * n; ++i) P[i] = 0.0;
    for (i = 0; i < n; ++i) P[i * n + i] = 0.01 * (double)(i + 1);
    P[1] = P[n] = 0.001; /* row-major (0,1) and (1,0) */
    OK(lgekf_set_state(f, q_set, dof, w_set, dof, a_set, dof, P, n * n));
    OK(lgekf_get_state(f, q, dof, w, dof, a, dof));
    for (i = 0; i < dof; ++i)
      CHECK(fabs(q[i] - q_set[i]) < 1e-12 && w[i] == w_set[i] && a[i] == a_set[i]);
    OK(lgekf_get_covariance(f, cov, n * n));
    for (i = 0; i < n * n; ++i) CHECK(fabs(cov[i] - P[i]) < 1e-15);
    { /* gyroscope bias: from a still window, read back, set with a covariance */
      double b[3] = {0.01, -0.02, 0.03}, out[3] = {0, 0, 0}, still[30];
      size_t imus = 0;
      for (k = 0; k < 30; ++k) still[k] = b[k % 3];
      OK(lgekf_initialize_gyro_bias_from_still(f, still, 30, &imus));
      CHECK(imus == 1);
      OK(lgekf_get_gyro_bias(f, out, 3));
      for (k = 0; k < 3; ++k) CHECK(fabs(out[k] - b[k]) < 1e-15);
      OK(lgekf_set_gyro_bias(f, b, 3, 0.05));
      OK(lgekf_get_covariance(f, cov, n * n));
      CHECK(fabs(cov[n * n - 1] - 0.05 * 0.05) < 1e-15);
    }
    { /* the first still period of a whole recording: 1 s moving, then 1 s still at 100 Hz */
      static double g[600], acc[600];
      double b[3] = {0.004, -0.006, 0.002}, out[3] = {1, 1, 1};
      size_t start = 99, end = 99;
      for (k = 0; k < 200; ++k) {
        for (i = 0; i < 3; ++i) {
          g[3 * k + i] = k < 100 ? 0.8 * sin(0.2 * (double)k + (double)i) : b[i];
          acc[3 * k + i] = i == 2 ? 9.81 : 0.0;
        }
      }
      OK(lgekf_initialize_gyro_bias_from_first_still(f, g, acc, 300, 0.01, &start, &end));
      CHECK(start == 0 && end == 0); /* the first second moves: none, nothing changed */
      OK(lgekf_initialize_gyro_bias_from_first_still(f, g, acc, 600, 0.01, &start, &end));
      CHECK(start >= 100 && start <= 110 && end == 200);
      OK(lgekf_get_gyro_bias(f, out, 3));
      for (k = 0; k < 3; ++k) CHECK(fabs(out[k] - b[k]) < 1e-12);
      BAD(lgekf_initialize_gyro_bias_from_first_still(f, g, acc, 599, 0.01, &start, &end),
          LGEKF_SIZE_MISMATCH);
      BAD(lgekf_initialize_gyro_bias_from_first_still(f, NULL, acc, 600, 0.01, &start, &end),
          LGEKF_NULL_POINTER);
      BAD(lgekf_initialize_gyro_bias_from_first_still(f, g, acc, 600, 0.0, &start, &end),
          LGEKF_INVALID_DT);
      OK(lgekf_set_gyro_bias(f, b, 3, 0.05));
    }
    OK(lgekf_set_state(f, q_true, dof, w_set, dof, a_set, dof, NULL, 0)); /* keeps P */
    OK(lgekf_get_covariance(f, cov, n * n));
    CHECK(cov[1] == 0.001 && cov[n + 1] == 0.02);
  }

  /* Initialise from one frame. */
  OK(lgekf_initialize_from_markers(f, z, 3 * nm));
  {
    double q[MAXN], w[MAXN], a[MAXN];
    OK(lgekf_get_state(f, q, dof, w, dof, a, dof));
    for (i = 0; i < dof; ++i) CHECK(fabs(q[i] - q_true[i]) < 1e-6 && w[i] == 0.0);
  }

  /* The model a filter runs on; the model handle may go first. */
  {
    lgekf_model *fm = NULL;
    lgekf_filter *euler = NULL;
    lgekf_model *em = NULL;
    OK(lgekf_filter_model(f, &fm));
    CHECK(count_of(lgekf_model_joint_count, fm) == 2);
    cfg.representation = LGEKF_REPRESENTATION_EULER;
    cfg.euler_order = LGEKF_EULER_ZYX;
    OK(lgekf_create(model, &cfg, &euler));
    OK(lgekf_filter_model(euler, &em));
    OK(lgekf_model_representation(em, &kind));
    CHECK(kind == LGEKF_REPRESENTATION_EULER);
    CHECK(count_of(lgekf_model_joint_count, em) == 4);
    CHECK(count_of(lgekf_model_lie_joint_count, em) == 2);
    OK(lgekf_model_lie_joint_name(em, 0, &name));
    CHECK(name && strcmp(name, "shoulder") == 0);
    lgekf_model_destroy(model); /* the filters keep their own reference */
    model = NULL;
    for (k = 0; k < 200; ++k) {
      OK(lgekf_predict(euler, 0.01));
      OK(lgekf_update_markers(euler, z, 3 * nm, &used));
    }
    OK(lgekf_get_joint_rotations(euler, R, 9 * nr));
    OK(lgekf_get_joint_rotations(f, R + 18, 9 * nr));
    CHECK(frobenius_error(R, R + 18) < 1e-3); /* same rotation in both representations */
    lgekf_model_destroy(fm);
    lgekf_model_destroy(em);
    lgekf_destroy(euler);
  }
  lgekf_destroy(f);

  /* Floating base and no fusion. */
  {
    lgekf_model *fb = load(ARM_URDF, ARM_LAYOUT, LGEKF_MODEL_FLOATING_BASE);
    OK(lgekf_model_joint_kind(fb, 0, &kind));
    CHECK(kind == LGEKF_JOINT_FLOATING);
    OK(lgekf_model_dof(fb, &dof));
    CHECK(dof == 10);
    lgekf_model_destroy(fb);
  }
  /* Calibration: a subject with a 3 cm longer upper arm and moved markers, seen in 12 poses. */
  {
    static const char *SUBJECT_URDF =
        "<robot name=\"arm\">"
        "  <link name=\"torso\"/><link name=\"upper\"/><link name=\"fore\"/>"
        "  <joint name=\"shoulder\" type=\"spherical\"><origin xyz=\"0 0 0\"/>"
        "    <parent link=\"torso\"/><child link=\"upper\"/></joint>"
        "  <joint name=\"elbow\" type=\"continuous\"><origin xyz=\"0.01 0 -0.33\"/>"
        "    <axis xyz=\"0 1 0\"/><parent link=\"upper\"/><child link=\"fore\"/></joint>"
        "</robot>";
    static const char *SUBJECT_LAYOUT =
        "{\"markers\": ["
        "  {\"name\": \"u1\", \"link\": \"upper\", \"position\": [0.05, 0.01, -0.05]},"
        "  {\"name\": \"u2\", \"link\": \"upper\", \"position\": [0.0, 0.06, -0.16]},"
        "  {\"name\": \"u3\", \"link\": \"upper\", \"position\": [-0.05, 0.0, -0.24]},"
        "  {\"name\": \"f1\", \"link\": \"fore\", \"position\": [0.05, 0.0, -0.06]},"
        "  {\"name\": \"f2\", \"link\": \"fore\", \"position\": [0.0, 0.05, -0.14]},"
        "  {\"name\": \"f3\", \"link\": \"fore\", \"position\": [-0.03, 0.01, -0.29]}]}";
    lgekf_model *tmpl = load(ARM_URDF, ARM_LAYOUT, 0);
    lgekf_model *subject = load(SUBJECT_URDF, SUBJECT_LAYOUT, 0);
    enum { FRAMES = 12 };
    double frames[FRAMES * 18], pose[4];
    for (int k = 0; k < FRAMES; ++k) {
      pose[0] = 0.5 * sin(1.3 * k);
      pose[1] = 0.5 * cos(0.7 * k);
      pose[2] = 0.4 * sin(2.1 * k + 1.0);
      pose[3] = 0.2 + 0.1 * k;
      OK(lgekf_model_marker_positions(subject, pose, 4, frames + 18 * k, 18));
    }
    lgekf_model *cal = NULL;
    lgekf_calibration_report rep;
    OK(lgekf_calibrate(tmpl, frames, FRAMES * 18, FRAMES, 0, &cal, &rep));
    CHECK(cal != NULL && rep.frames_used == FRAMES);
    CHECK(rep.mean_before > 5e-3 && rep.mean_after < 1e-4 && rep.poorly_fitting == 0);
    /* Saved as URDF + layout and loaded back, the calibrated model explains the frames. */
    size_t nu = 0, nl = 0;
    OK(lgekf_model_to_urdf(cal, NULL, 0, &nu));
    OK(lgekf_model_layout_json(cal, NULL, 0, &nl));
    char *urdf = (char *)malloc(nu), *layout = (char *)malloc(nl);
    CHECK(urdf != NULL && layout != NULL);
    OK(lgekf_model_to_urdf(cal, urdf, nu, &nu));
    OK(lgekf_model_layout_json(cal, layout, nl, &nl));
    CHECK(strlen(urdf) + 1 == nu && strlen(layout) + 1 == nl);
    lgekf_model *back = load(urdf, layout, 0);
    double a[18], b[18], worst = 0.0;
    OK(lgekf_model_marker_positions(cal, pose, 4, a, 18));
    OK(lgekf_model_marker_positions(back, pose, 4, b, 18));
    for (int i = 0; i < 18; ++i) worst = fmax(worst, fabs(a[i] - b[i]));
    CHECK(worst < 1e-12);
    free(urdf);
    free(layout);
    lgekf_model_destroy(back);
    lgekf_model_destroy(cal);
    lgekf_model_destroy(subject);
    lgekf_model_destroy(tmpl);
  }
  lgekf_destroy(NULL);
  lgekf_model_destroy(NULL);
}

/* ---------------------------------------------------------------------------------------- */
/* Gimbal lock through the C API (DESIGN §5.1)                                               */

static void gimbal_truth(double t, double *r) {
  const double ey[3] = {0.0, 1.0, 0.0}, ez[3] = {0.0, 0.0, 1.0};
  double ry[9], rz[9];
  axis_angle(ey, 0.5 * PI * quintic(t), ry);
  axis_angle(ez, 0.5 * PI * quintic(t - 1.0), rz);
  mat_mul(rz, ry, r);
}

static double gimbal_run(int32_t representation) {
  const double p[2][3] = {{0.3, 0.0, 0.1}, {0.0, 0.2, 0.25}};
  lgekf_model *model = load(GIMBAL_URDF, GIMBAL_LAYOUT, 0);
  lgekf_filter *f = NULL;
  lgekf_config cfg;
  double max_df = 0.0;
  int k, m, r;
  OK(lgekf_config_default(&cfg));
  cfg.representation = representation;
  cfg.euler_order = LGEKF_EULER_XYZ;
  cfg.marker_std = 1e-4;
  cfg.jerk_rotation = 1e4;
  cfg.initial_position_std = 1e-3;
  cfg.initial_velocity_std = 1e-3;
  cfg.initial_acceleration_std = 1e-3;
  OK(lgekf_create(model, &cfg, &f));
  lgekf_model_destroy(model);
  if (!f) return INFINITY;
  for (k = 1; k <= 200; ++k) {
    double t = 0.01 * k, rt[9], re[9], z[6];
    gimbal_truth(t, rt);
    for (m = 0; m < 2; ++m)
      for (r = 0; r < 3; ++r)
        z[3 * m + r] = rt[3 * r] * p[m][0] + rt[3 * r + 1] * p[m][1] + rt[3 * r + 2] * p[m][2];
    OK(lgekf_predict(f, 0.01));
    OK(lgekf_update_markers(f, z, 6, NULL));
    OK(lgekf_get_joint_rotations(f, re, 9));
    max_df = fmax(max_df, frobenius_error(re, rt));
  }
  lgekf_destroy(f);
  return max_df;
}

static void test_gimbal(void) {
  double lie = gimbal_run(LGEKF_REPRESENTATION_LIE);
  double euler = gimbal_run(LGEKF_REPRESENTATION_EULER);
  printf("gimbal lock through the C API, max D_F over 2 s: LG-EKF %.3e, Euler EKF (XYZ) %.3e "
         "(ratio %.0f)\n", lie, euler, euler / lie);
  CHECK(lie <= 1e-3);
  CHECK(euler >= 10.0 * lie);
}

/* ---------------------------------------------------------------------------------------- */
/* Bad inputs: status, message, and the state exactly as before                              */

static void test_bad_inputs(void) {
  lgekf_model *model = load(ARM_URDF, ARM_LAYOUT, 0);
  lgekf_model *out_model = NULL;
  lgekf_filter *f = NULL, *out_filter = NULL;
  lgekf_config cfg;
  snapshot *before, *after;
  size_t dof = 4, nm = 6, n = 12, k, idx = 12345, used = 12345;
  double z[18], q[MAXN], w[MAXN], a[MAXN], buf[9 * MAXN * MAXN], sentinel = -12345.0;
  const char *name = NULL;
  int32_t kind = -7, st[MAXN];
  uint8_t flag = 7;
  double q0[4] = {0.3, -0.2, 0.5, 0.7};

  if (!model) return;
  printf("| bad input | status | message |\n|---|---|---|\n");

  /* Loading. */
  BAD(lgekf_model_from_urdf_string(NULL, NULL, 0, &out_model), LGEKF_NULL_POINTER);
  BAD(lgekf_model_from_urdf_string(ARM_URDF, NULL, 0, NULL), LGEKF_NULL_POINTER);
  BAD(lgekf_model_from_urdf_string("<robot name=\"x\"><link name=", NULL, 0, &out_model),
      LGEKF_INVALID_URDF);
  BAD(lgekf_model_from_urdf_string("<robot name=\"x\"><link name=\"a\"/><joint name=\"j\" "
                                   "type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>"
                                   "</joint></robot>", NULL, 0, &out_model),
      LGEKF_INVALID_URDF);
  BAD(lgekf_model_from_urdf_string("<robot name=\"x\"><link name=\"a\"/><link name=\"b\"/>"
                                   "<joint name=\"j\" type=\"revolute\"><origin xyz=\"0 nan 0\"/>"
                                   "<parent link=\"a\"/><child link=\"b\"/></joint></robot>",
                                   NULL, 0, &out_model),
      LGEKF_INVALID_URDF);
  BAD(lgekf_model_from_urdf_string(ARM_URDF, "{\"markers\": [", 0, &out_model),
      LGEKF_INVALID_LAYOUT);
  BAD(lgekf_model_from_urdf_string(ARM_URDF,
                                   "{\"markers\": [{\"name\": \"m\", \"link\": \"nowhere\", "
                                   "\"position\": [0, 0, 0]}]}", 0, &out_model),
      LGEKF_INVALID_LAYOUT);
  BAD(lgekf_model_from_urdf_string(ARM_URDF,
                                   "{\"markers\": [{\"name\": \"m\", \"link\": \"upper\", "
                                   "\"position\": [0, 0]}]}", 0, &out_model),
      LGEKF_INVALID_LAYOUT);
  BAD(lgekf_model_from_urdf_string(ARM_URDF,
                                   "{\"markers\": [{\"name\": \"m\", \"link\": \"upper\", "
                                   "\"position\": [0, 0, 0]}, {\"name\": \"m\", \"link\": "
                                   "\"fore\", \"position\": [0, 0, 0]}]}", 0, &out_model),
      LGEKF_INVALID_LAYOUT);
  BAD(lgekf_model_from_urdf_string(ARM_URDF, NULL, 0x80, &out_model), LGEKF_INVALID_ARGUMENT);
  BAD(lgekf_model_from_urdf_string("<robot name=\"\xff\"/>", NULL, 0, &out_model),
      LGEKF_INVALID_ARGUMENT);
  BAD(lgekf_model_from_urdf_file("/nonexistent/arm.urdf", NULL, 0, &out_model), LGEKF_IO_ERROR);
  CHECK(out_model == NULL); /* never written on error */

  /* Model queries. */
  BAD(lgekf_model_dof(NULL, &k), LGEKF_NULL_POINTER);
  BAD(lgekf_model_dof(model, NULL), LGEKF_NULL_POINTER);
  BAD(lgekf_model_joint_name(model, 2, &name), LGEKF_INDEX_OUT_OF_RANGE);
  BAD(lgekf_model_joint_kind(model, 99, &kind), LGEKF_INDEX_OUT_OF_RANGE);
  BAD(lgekf_model_marker_name(model, 6, &name), LGEKF_INDEX_OUT_OF_RANGE);
  BAD(lgekf_model_joint_index(model, "knee", &idx), LGEKF_UNKNOWN_NAME);
  BAD(lgekf_model_marker_index(model, "LSHO", &idx), LGEKF_UNKNOWN_NAME);
  BAD(lgekf_model_imu_index(model, "pelvis_imu", &idx), LGEKF_UNKNOWN_NAME);
  BAD(lgekf_model_link_index(model, "hand", &idx), LGEKF_UNKNOWN_NAME);
  BAD(lgekf_model_joint_index(model, NULL, &idx), LGEKF_NULL_POINTER);
  CHECK(name == NULL && kind == -7 && idx == 12345);
  BAD(lgekf_model_forward_kinematics(model, q0, 3, buf, 48), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_model_forward_kinematics(model, q0, 4, buf, 47), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_model_forward_kinematics(model, q0, 4, NULL, 48), LGEKF_NULL_POINTER);
  q0[1] = NAN;
  buf[0] = sentinel;
  BAD(lgekf_model_forward_kinematics(model, q0, 4, buf, 48), LGEKF_NON_FINITE);
  BAD(lgekf_model_marker_positions(model, q0, 4, buf, 18), LGEKF_NON_FINITE);
  CHECK(buf[0] == sentinel);
  q0[1] = -0.2;
  BAD(lgekf_model_observability(model, q0, 4, NULL, 0, NULL, NULL, 0, NULL, 0, NULL, 0),
      LGEKF_NULL_POINTER);
  BAD(lgekf_model_observability(model, q0, 4, NULL, 0, &k, buf, 3, NULL, 0, NULL, 0),
      LGEKF_SIZE_MISMATCH);

  /* Configuration. */
  BAD(lgekf_config_default(NULL), LGEKF_NULL_POINTER);
  BAD(lgekf_create(NULL, NULL, &out_filter), LGEKF_NULL_POINTER);
  BAD(lgekf_create(model, NULL, NULL), LGEKF_NULL_POINTER);
  OK(lgekf_config_default(&cfg));
  cfg.marker_std = -1.0;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  cfg.marker_std = NAN;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.jerk_rotation = INFINITY;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.gravity[1] = NAN;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.representation = 7;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.euler_order = -1;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.marker_iterations = 0;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.adapt_noise = 2;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  CHECK(out_filter == NULL);

  /* Calibration and the text forms of a model. */
  {
    double frames[18] = {0};
    lgekf_model *cal = NULL;
    size_t needed = 0;
    char small[8] = "sentine";
    BAD(lgekf_calibrate(model, frames, 17, 1, 0, &cal, NULL), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_calibrate(model, NULL, 18, 1, 0, &cal, NULL), LGEKF_NULL_POINTER);
    BAD(lgekf_calibrate(model, frames, 18, 1, 0, NULL, NULL), LGEKF_NULL_POINTER);
    frames[4] = INFINITY;
    BAD(lgekf_calibrate(model, frames, 18, 1, 0, &cal, NULL), LGEKF_NON_FINITE);
    for (int i = 0; i < 18; ++i) frames[i] = NAN;
    BAD(lgekf_calibrate(model, frames, 18, 1, 0, &cal, NULL), LGEKF_NOT_ENOUGH_MARKERS);
    CHECK(cal == NULL);
    BAD(lgekf_model_to_urdf(model, small, sizeof small, &needed), LGEKF_SIZE_MISMATCH);
    CHECK(needed > sizeof small && strcmp(small, "sentine") == 0);
    BAD(lgekf_model_layout_json(model, small, sizeof small, NULL), LGEKF_NULL_POINTER);
  }
  OK(lgekf_config_default(&cfg));
  CHECK(cfg.max_abs_coordinate == 1e4 && cfg.max_dt == 1.0 && cfg.auto_reinit == 1);
  CHECK(cfg.reinit_occlusion == 0.5 && cfg.reinit_nis == 100.0 && cfg.reinit_nis_time == 0.25);
  cfg.auto_reinit = 2;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.max_dt = 0.0;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  OK(lgekf_config_default(&cfg));
  cfg.max_abs_coordinate = 1e300;
  BAD(lgekf_create(model, &cfg, &out_filter), LGEKF_INVALID_CONFIG);
  CHECK(out_filter == NULL);

  /* A filter in motion, then every bad call with the state compared. */
  OK(lgekf_config_default(&cfg));
  OK(lgekf_create(model, &cfg, &f));
  if (!f) {
    lgekf_model_destroy(model);
    return;
  }
  q0[1] = -0.2;
  OK(lgekf_model_marker_positions(model, q0, dof, z, 18));
  for (k = 0; k < 5; ++k) {
    OK(lgekf_predict(f, 0.01));
    OK(lgekf_update_markers(f, z, 18, NULL));
  }
  before = take_snapshot(f);

  BAD(lgekf_predict(NULL, 0.01), LGEKF_NULL_POINTER);
  BAD(lgekf_predict(f, 0.0), LGEKF_INVALID_DT);
  BAD(lgekf_predict(f, -0.01), LGEKF_INVALID_DT);
  BAD(lgekf_predict(f, NAN), LGEKF_INVALID_DT);
  BAD(lgekf_predict(f, INFINITY), LGEKF_INVALID_DT);
  BAD(lgekf_update_markers(NULL, z, 18, &used), LGEKF_NULL_POINTER);
  BAD(lgekf_update_markers(f, NULL, 18, &used), LGEKF_NULL_POINTER);
  BAD(lgekf_update_markers(f, z, 17, &used), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_update_markers(f, z, 0, &used), LGEKF_SIZE_MISMATCH);
  z[4] = INFINITY;
  BAD(lgekf_update_markers(f, z, 18, &used), LGEKF_NON_FINITE);
  BAD(lgekf_initialize_from_markers(f, z, 18), LGEKF_NON_FINITE);
  z[4] = -INFINITY;
  BAD(lgekf_update_markers(f, z, 18, &used), LGEKF_NON_FINITE);
  CHECK(used == 12345);
  {
    double occluded[18];
    for (k = 0; k < 18; ++k) occluded[k] = NAN;
    BAD(lgekf_initialize_from_markers(f, occluded, 18), LGEKF_NOT_ENOUGH_MARKERS);
    BAD(lgekf_initialize_from_markers(f, occluded, 19), LGEKF_SIZE_MISMATCH);
  }
  {
    double gyro[3] = {0, 0, 0}, acc[3] = {0, 0, 9.81};
    BAD(lgekf_update_imu(f, gyro, 2, acc, 3, &used), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_update_imu(f, gyro, 3, acc, 6, &used), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_update_imu(f, NULL, 3, acc, 3, &used), LGEKF_NULL_POINTER);
    acc[2] = INFINITY;
    BAD(lgekf_update_imu(f, gyro, 3, acc, 3, &used), LGEKF_NON_FINITE);
    CHECK(used == 12345);
  }
  /* set_state */
  {
    double qs[4] = {0.1, 0.2, 0.3, 0.4}, ws[4] = {0, 0, 0, 0}, as[4] = {0, 0, 0, 0};
    double P[9 * MAXN * MAXN];
    size_t nn = 0, nn2;
    OK(lgekf_filter_state_dim(f, &nn)); /* 15: the arm's 12 and its IMU's gyroscope bias */
    CHECK(nn == 15);
    nn2 = nn * nn;
    BAD(lgekf_set_state(f, qs, 3, ws, 4, as, 4, NULL, 0), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_set_state(f, qs, 4, ws, 5, as, 4, NULL, 0), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_set_state(f, qs, 4, ws, 4, NULL, 4, NULL, 0), LGEKF_NULL_POINTER);
    qs[2] = NAN;
    BAD(lgekf_set_state(f, qs, 4, ws, 4, as, 4, NULL, 0), LGEKF_NON_FINITE);
    qs[2] = 0.3;
    ws[1] = INFINITY;
    BAD(lgekf_set_state(f, qs, 4, ws, 4, as, 4, NULL, 0), LGEKF_NON_FINITE);
    ws[1] = 0.0;
    for (k = 0; k < nn2; ++k) P[k] = 1.0; /* rank 1: not positive definite */
    BAD(lgekf_set_state(f, qs, 4, ws, 4, as, 4, P, nn2), LGEKF_NOT_POSITIVE_DEFINITE);
    BAD(lgekf_set_state(f, qs, 4, ws, 4, as, 4, P, nn2 - 1), LGEKF_SIZE_MISMATCH);
    for (k = 0; k < nn2; ++k) P[k] = (k % (nn + 1) == 0) ? 1.0 : 0.0;
    P[5] = NAN;
    BAD(lgekf_set_state(f, qs, 4, ws, 4, as, 4, P, nn2), LGEKF_NON_FINITE);
  }
  /* gyroscope bias */
  {
    double b[3] = {0.01, -0.02, 0.03}, out[3] = {0, 0, 0}, still[30];
    size_t imus = 0;
    BAD(lgekf_set_gyro_bias(f, b, 2, 0.0), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_get_gyro_bias(f, out, 4), LGEKF_SIZE_MISMATCH);
    b[1] = NAN;
    BAD(lgekf_set_gyro_bias(f, b, 3, 0.0), LGEKF_NON_FINITE);
    b[1] = -0.02;
    for (k = 0; k < 30; ++k) still[k] = b[k % 3];
    still[4] += 1.0; /* it moved */
    BAD(lgekf_initialize_gyro_bias_from_still(f, still, 30, &imus), LGEKF_INVALID_ARGUMENT);
    CHECK(imus == 0);
    BAD(lgekf_set_gyro_bias(f, b, 3, -1.0), LGEKF_INVALID_CONFIG);
  }
  /* marker weights: wrong length, NaN, negative, beyond 1e6; the weights stay 1 */
  {
    double mw[6] = {1, 1, 1, 1, 1, 1}, got[6] = {0, 0, 0, 0, 0, 0};
    BAD(lgekf_set_marker_weights(f, mw, 5), LGEKF_SIZE_MISMATCH);
    BAD(lgekf_set_marker_weights(f, NULL, 6), LGEKF_NULL_POINTER);
    mw[2] = NAN;
    BAD(lgekf_set_marker_weights(f, mw, 6), LGEKF_NON_FINITE);
    mw[2] = -1.0;
    BAD(lgekf_set_marker_weights(f, mw, 6), LGEKF_INVALID_ARGUMENT);
    mw[2] = 2e6;
    BAD(lgekf_set_marker_weights(f, mw, 6), LGEKF_INVALID_ARGUMENT);
    BAD(lgekf_get_marker_weights(f, got, 5), LGEKF_SIZE_MISMATCH);
    OK(lgekf_get_marker_weights(f, got, 6));
    CHECK(got[0] == 1.0 && got[2] == 1.0 && got[5] == 1.0);
  }
  /* getters: outputs untouched on error */
  for (k = 0; k < MAXN; ++k) q[k] = w[k] = a[k] = sentinel;
  BAD(lgekf_get_state(f, q, 3, w, 4, a, 4), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_state(f, q, 4, w, 4, NULL, 4), LGEKF_NULL_POINTER);
  BAD(lgekf_get_state(NULL, q, 4, w, 4, a, 4), LGEKF_NULL_POINTER);
  CHECK(q[0] == sentinel && w[0] == sentinel && a[0] == sentinel);
  buf[0] = sentinel;
  BAD(lgekf_get_covariance(f, buf, n * n - 1), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_joint_rotations(f, buf, 9), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_joint_quaternions(f, buf, 4), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_predicted_markers(f, buf, 3), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_velocities(f, buf, 5), LGEKF_SIZE_MISMATCH);
  BAD(lgekf_get_accelerations(f, NULL, 4), LGEKF_NULL_POINTER);
  BAD(lgekf_get_marker_nis(f, buf, nm + 1), LGEKF_SIZE_MISMATCH);
  CHECK(buf[0] == sentinel);
  st[0] = -3;
  BAD(lgekf_get_marker_status(f, st, nm - 1), LGEKF_SIZE_MISMATCH);
  CHECK(st[0] == -3);
  BAD(lgekf_get_gate_suspended(f, NULL), LGEKF_NULL_POINTER);
  BAD(lgekf_get_gate_suspended(NULL, &flag), LGEKF_NULL_POINTER);
  BAD(lgekf_get_imu_nis(f, NULL), LGEKF_NULL_POINTER);
  BAD(lgekf_filter_model(f, NULL), LGEKF_NULL_POINTER);
  CHECK(flag == 7);

  after = take_snapshot(f);
  CHECK(same_snapshot(before, after));
  printf("bad inputs: filter state (q, omega, alpha, P) bit-identical before and after: %s\n",
         same_snapshot(before, after) ? "yes" : "NO");
  /* Occlusion is normal input, not an error. */
  {
    double occluded[18];
    for (k = 0; k < 18; ++k) occluded[k] = NAN;
    OK(lgekf_update_markers(f, occluded, 18, &used));
    CHECK(used == 0);
  }
  /* A marker of weight 0 is ignored: it reads as occluded. */
  {
    double mw[6] = {1, 1, 0, 1, 1, 1}, got[6];
    int32_t status[6];
    OK(lgekf_set_marker_weights(f, mw, 6));
    OK(lgekf_get_marker_weights(f, got, 6));
    CHECK(got[2] == 0.0 && got[3] == 1.0);
    OK(lgekf_model_marker_positions(model, q0, 4, z, 18));
    OK(lgekf_initialize_from_markers(f, z, 18));
    OK(lgekf_update_markers(f, z, 18, &used));
    OK(lgekf_get_marker_status(f, status, 6));
    CHECK(used == 5 && status[2] == LGEKF_MARKER_OCCLUDED && status[3] == LGEKF_MARKER_USED);
  }
  CHECK(strcmp(lgekf_status_string(999), "LGEKF_UNKNOWN_STATUS") == 0);
  CHECK(strcmp(lgekf_status_string(LGEKF_POISONED), "LGEKF_POISONED") == 0);
  OK(lgekf_model_dof(model, &dof));
  CHECK(lgekf_last_error_message()[0] == '\0'); /* success clears the message */

  free(before);
  free(after);
  lgekf_destroy(f);
  lgekf_model_destroy(model);
}

int main(int argc, char **argv) {
  const char *which = argc > 1 ? argv[1] : "all";
  int all = strcmp(which, "all") == 0, ran = 0;
  if (all || strcmp(which, "flow") == 0) { test_flow(); ran = 1; }
  if (all || strcmp(which, "gimbal") == 0) { test_gimbal(); ran = 1; }
  if (all || strcmp(which, "bad_inputs") == 0) { test_bad_inputs(); ran = 1; }
  if (!ran) {
    fprintf(stderr, "unknown test '%s' (flow, gimbal, bad_inputs, all)\n", which);
    return 2;
  }
  printf("%s: %d checks, %d failed\n", which, g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
