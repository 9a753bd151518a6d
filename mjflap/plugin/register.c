// mjflap MuJoCo plugin library: registration and shared helpers.
#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "common.h"

#if defined(__GNUC__)
#define MJFLAP_EXPORT __attribute__((visibility("default")))
#else
#define MJFLAP_EXPORT
#endif

// MuJoCo version of the headers this library was compiled against
// (mjVERSION_HEADER); Python compares it with mujoco.mj_version().
MJFLAP_EXPORT int mjflap_plugin_mujoco_version(void) { return mjVERSION_HEADER; }

// version of the config / state / sensor contract (README.md)
MJFLAP_EXPORT int mjflap_plugin_abi(void) { return MJFLAP_PLUGIN_ABI; }

// global plugin slots of mjflap.wing and mjflap.kinematics (mjModel.plugin
// holds each instance's slot); -1 if the plugins were not registered
static int wing_slot = -1, kinematics_slot = -1;
MJFLAP_EXPORT int mjflap_plugin_wing_slot(void) { return wing_slot; }
MJFLAP_EXPORT int mjflap_plugin_kinematics_slot(void) { return kinematics_slot; }

// Parse a whitespace-separated list of numbers from config key `key` into out
// (at most max_n); *n receives the count. Returns 0 on success, -1 (after
// mju_warning naming the key) on a malformed or too long list. A missing key
// gives *n = 0.
int mjflap_config_numbers(const mjModel* m, int instance, const char* key, mjtNum* out,
                          int max_n, int* n) {
  const char* s = mj_getPluginConfig(m, instance, key);
  *n = 0;
  if (!s) {
    return 0;
  }
  const char* p = s;
  while (*p) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r' || *p == ',') {
      p++;
    }
    if (!*p) {
      break;
    }
    char* end = NULL;
    errno = 0;
    double v = strtod(p, &end);
    if (end == p || errno == ERANGE) {
      mju_warning("mjflap plugin instance %d: config '%s' is not a list of numbers: '%s'",
                  instance, key, s);
      return -1;
    }
    if (*n >= max_n) {
      mju_warning("mjflap plugin instance %d: config '%s' has more than %d numbers",
                  instance, key, max_n);
      return -1;
    }
    out[(*n)++] = v;
    p = end;
  }
  return 0;
}

// Integer config value (fallback if absent or empty); -1 on a malformed value.
int mjflap_config_int(const mjModel* m, int instance, const char* key, int fallback, int* out) {
  mjtNum v[1];
  int n = 0;
  if (mjflap_config_numbers(m, instance, key, v, 1, &n)) {
    return -1;
  }
  *out = n ? (int)v[0] : fallback;
  if (n && (mjtNum)(*out) != v[0]) {
    mju_warning("mjflap plugin instance %d: config '%s' must be an integer", instance, key);
    return -1;
  }
  return 0;
}

// The body a plugin instance is attached to (-1: none).
int mjflap_instance_body(const mjModel* m, int instance) {
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_plugin[b] == instance) {
      return b;
    }
  }
  return -1;
}

// Degrees of freedom that move `body` (its own and its ancestors', world
// excluded), ascending; returns their count, or -1 if more than max_n.
int mjflap_dof_chain(const mjModel* m, int body, int* dofs, int max_n) {
  int n = 0;
  for (int d = 0; d < m->nv; d++) {
    int b = body;
    int moves = 0;
    while (b > 0) {
      if (b == m->dof_bodyid[d]) {
        moves = 1;
        break;
      }
      b = m->body_parentid[b];
    }
    if (moves) {
      if (n >= max_n) {
        return -1;
      }
      if (dofs) {
        dofs[n] = d;
      }
      n++;
    }
  }
  return n;
}

mjPLUGIN_LIB_INIT(mjflap) {
  if (mj_version() != mjVERSION_HEADER) {
    mju_warning("mjflap plugin library: compiled against MuJoCo %d, running %d; plugins not "
                "registered (reinstall mjflap to rebuild it)", mjVERSION_HEADER, mj_version());
    return;
  }
  wing_slot = mjflap_register_wing();
  kinematics_slot = mjflap_register_kinematics();
}

void mjflap_free_instance(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

void mjflap_copy_instance(mjData* dest, const mjData* src, int instance, size_t size) {
  void* copy = malloc(size);
  if (!copy) {
    mju_error("mjflap: out of memory copying plugin instance %d", instance);
    return;
  }
  memcpy(copy, (const void*)src->plugin_data[instance], size);
  free((void*)dest->plugin_data[instance]);
  dest->plugin_data[instance] = (uintptr_t)copy;
}
