/*
 * A downstream C program for the packaging test: built against an installed lgekf through
 * find_package(lgekf) (lgekf::lgekf and lgekf::lgekf_static) and through pkg-config (lgekf,
 * lgekf-static). Runs a few frames of the gimbal scenario and checks header and library agree.
 */
#include <lgekf.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *URDF =
    "<robot name=\"gimbal\"><link name=\"base\"/><link name=\"body\"/>"
    "<joint name=\"ball\" type=\"spherical\"><parent link=\"base\"/><child link=\"body\"/></joint>"
    "</robot>";
static const char *LAYOUT =
    "{\"markers\": [{\"name\": \"m1\", \"link\": \"body\", \"position\": [0.3, 0.0, 0.1]},"
    " {\"name\": \"m2\", \"link\": \"body\", \"position\": [0.0, 0.2, 0.25]}]}";

#define TRY(call)                                                                        \
  do {                                                                                   \
    lgekf_status s_ = (call);                                                            \
    if (s_ != LGEKF_OK) {                                                                \
      fprintf(stderr, "%s -> %s: %s\n", #call, lgekf_status_string(s_),                  \
              lgekf_last_error_message());                                               \
      return 1;                                                                          \
    }                                                                                    \
  } while (0)

int main(void) {
  lgekf_model *model = NULL;
  lgekf_filter *filter = NULL;
  lgekf_config cfg;
  double z[6], quat[4];
  size_t used = 0;
  int k;
  if (strcmp(lgekf_version(), LGEKF_VERSION_STRING) != 0) {
    fprintf(stderr, "header %s, library %s\n", LGEKF_VERSION_STRING, lgekf_version());
    return 1;
  }
  if (lgekf_abi_version() != LGEKF_ABI_VERSION) {
    fprintf(stderr, "header ABI %d, library ABI %u\n", LGEKF_ABI_VERSION, (unsigned)lgekf_abi_version());
    return 1;
  }
  TRY(lgekf_model_from_urdf_string(URDF, LAYOUT, 0, &model));
  TRY(lgekf_config_default(&cfg));
  TRY(lgekf_create(model, &cfg, &filter));
  lgekf_model_destroy(model);
  for (k = 1; k <= 10; ++k) {
    /* The body turns about z at 1 rad/s. */
    double a = 0.01 * k, c = cos(a), s = sin(a);
    z[0] = 0.3 * c;  z[1] = 0.3 * s;  z[2] = 0.1;
    z[3] = -0.2 * s; z[4] = 0.2 * c;  z[5] = 0.25;
    TRY(lgekf_predict(filter, 0.01));
    TRY(lgekf_update_markers(filter, z, 6, &used));
  }
  TRY(lgekf_get_joint_quaternions(filter, quat, 4));
  lgekf_destroy(filter);
  printf("lgekf %s: %zu markers used, joint quaternion (%.4f, %.4f, %.4f, %.4f)\n", lgekf_version(),
         used, quat[0], quat[1], quat[2], quat[3]);
  return used == 2 && fabs(quat[0]) > 0.9 ? 0 : 1;
}
