#include "fluxvla/sim/mujoco_handles.h"

#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/text.h"

namespace fluxvla::sim {

namespace {

// MuJoCo's default error handler prints and exits the process; ours throws, so a bad model or a
// GL failure is an error the caller sees (MuJoCo's own bindings do the same). Warnings go to the
// engine log.
[[noreturn]] void throw_mujoco_error(const char* message) { throw Error(fmt::format("MuJoCo: {}", message)); }
void log_mujoco_warning(const char* message) { log_warn("MuJoCo: {}", message); }

}  // namespace

void install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    mju_user_error = throw_mujoco_error;
    mju_user_warning = log_mujoco_warning;
  });
}

std::string mujoco_version() { return mj_versionString(); }

SpecPtr make_spec() {
  install_mujoco_handlers();
  SpecPtr spec(mj_makeSpec());
  if (!spec) throw Error("MuJoCo: mj_makeSpec failed");
  return spec;
}

SpecPtr parse_mjcf(const std::filesystem::path& path) {
  install_mujoco_handlers();
  char error[1024] = {0};
  SpecPtr spec(mj_parseXML(path.c_str(), nullptr, error, sizeof(error)));
  if (!spec) throw FormatError(fmt::format("{}: MuJoCo cannot parse this MJCF: {}", path.string(), error));
  return spec;
}

ModelPtr compile_spec(mjSpec* spec, std::string_view what) {
  ModelPtr model(mj_compile(spec, nullptr));
  if (!model)
    throw FormatError(fmt::format("{}: MuJoCo cannot compile the scene: {}", what, mjs_getError(spec)));
  return model;
}

ModelPtr load_mjcf(const std::filesystem::path& path) {
  install_mujoco_handlers();
  char error[1024] = {0};
  ModelPtr model(mj_loadXML(path.c_str(), nullptr, error, sizeof(error)));
  if (!model) throw FormatError(fmt::format("{}: MuJoCo cannot load this MJCF: {}", path.string(), error));
  return model;
}

std::string spec_to_mjcf(mjSpec* spec, std::string_view what) {
  char error[1024] = {0};
  std::string xml(1 << 16, '\0');
  int needed = mj_saveXMLString(spec, xml.data(), static_cast<int>(xml.size()), error, sizeof(error));
  if (needed > 0) {  // the buffer was too small: the return value is the size needed
    xml.assign(static_cast<size_t>(needed) + 1, '\0');
    needed = mj_saveXMLString(spec, xml.data(), static_cast<int>(xml.size()), error, sizeof(error));
  }
  if (needed != 0) throw FormatError(fmt::format("{}: MuJoCo cannot write MJCF: {}", what, error));
  xml.resize(xml.find('\0'));
  return xml;
}

DataPtr make_data(const mjModel* model) {
  DataPtr data(mj_makeData(model));
  if (!data) throw Error("MuJoCo: mj_makeData failed (out of memory?)");
  return data;
}

int require_id(const mjModel* model, mjtObj type, std::string_view name, std::string_view what) {
  const std::string key(name);
  const int id = mj_name2id(model, type, key.c_str());
  if (id >= 0) return id;
  int count = 0;
  switch (type) {
    case mjOBJ_BODY: count = model->nbody; break;
    case mjOBJ_JOINT: count = model->njnt; break;
    case mjOBJ_GEOM: count = model->ngeom; break;
    case mjOBJ_SITE: count = model->nsite; break;
    case mjOBJ_CAMERA: count = model->ncam; break;
    case mjOBJ_ACTUATOR: count = model->nu; break;
    default: break;
  }
  std::vector<std::string> names;
  for (int i = 0; i < count; ++i) {
    const char* n = mj_id2name(model, type, i);
    if (n != nullptr && *n != '\0') names.emplace_back(n);
  }
  const char* type_name = mju_type2Str(type);
  throw InvalidArgument(fmt::format("{}: no {} '{}'{} ({}s: {})", what, type_name ? type_name : "element",
                                    name, did_you_mean(key, names), type_name ? type_name : "element",
                                    join(names)));
}

void set_name(mjsElement* element, std::string_view name) {
  const std::string n(name);
  if (mjs_setName(element, n.c_str()) != 0)
    throw InvalidArgument(fmt::format("MuJoCo spec: cannot name an element '{}'", n));
}

std::array<double, 4> quat_from_axis_angle(const std::array<double, 3>& axis, double angle) {
  std::array<double, 4> q{};
  mju_axisAngle2Quat(q.data(), axis.data(), angle);
  return q;
}

std::array<double, 4> quat_multiply(const std::array<double, 4>& a, const std::array<double, 4>& b) {
  std::array<double, 4> q{};
  mju_mulQuat(q.data(), a.data(), b.data());
  return q;
}

std::array<double, 3> rotation_vector(const std::array<double, 4>& q) {
  std::array<double, 4> u = q;
  mju_normalize4(u.data());
  if (u[0] < 0) {  // the same rotation with angle in [0, pi]
    for (double& x : u) x = -x;
  }
  std::array<double, 3> v{};
  mju_quat2Vel(v.data(), u.data(), 1.0);
  return v;
}

}  // namespace fluxvla::sim
