// Owning handles for MuJoCo's C objects (mjSpec, mjModel, mjData) and the few conversions every
// sim file needs. MuJoCo 4.0.0 (cmake/FluxvlaMujoco.cmake).
//
// Ownership: SpecPtr / ModelPtr / DataPtr are unique_ptrs with MuJoCo's deleters; a compiled
// model is immutable after compile and may be shared read-only across threads (each thread steps
// its own mjData, STYLE.md 3). Errors: compile_spec() and load_mjcf() throw fluxvla::FormatError
// with MuJoCo's message and what was being built or loaded.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace fluxvla::sim {

struct SpecDeleter {
  void operator()(mjSpec* s) const { mj_deleteSpec(s); }
};
struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using SpecPtr = std::unique_ptr<mjSpec, SpecDeleter>;
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;
using DataPtr = std::unique_ptr<mjData, DataDeleter>;

// Replaces MuJoCo's process-wide error handler (print and exit) by one that throws
// fluxvla::Error("MuJoCo: ..."), and routes MuJoCo warnings to the engine log. Idempotent; every
// entry point of this header calls it, so models and renderers never exit the process.
void install_mujoco_handlers();

// "4.0.0" (mj_versionString of the loaded library).
std::string mujoco_version();

// A fresh empty spec (throws Error when MuJoCo cannot allocate one).
SpecPtr make_spec();
// Parses an MJCF file into a spec (for attaching published robots into a composed scene).
SpecPtr parse_mjcf(const std::filesystem::path& path);
// Compiles; `what` names the scene in the error ("task 'pick_cube': ...").
ModelPtr compile_spec(mjSpec* spec, std::string_view what);
// Loads and compiles an MJCF file directly.
ModelPtr load_mjcf(const std::filesystem::path& path);
// The compiled model written back as MJCF (mj_saveXML of the spec): `fluxvla sim export`.
std::string spec_to_mjcf(mjSpec* spec, std::string_view what);

DataPtr make_data(const mjModel* model);

// Id of a named element or throws InvalidArgument listing the model's names of that type
// ("no body 'cube' in task 'pick_cube' (bodies: world, table, ...)").
int require_id(const mjModel* model, mjtObj type, std::string_view name, std::string_view what);

// mjs_setName with a string_view.
void set_name(mjsElement* element, std::string_view name);

// Rotation helpers on MuJoCo's conventions (quaternions w, x, y, z).
std::array<double, 4> quat_from_axis_angle(const std::array<double, 3>& axis, double angle);
std::array<double, 4> quat_multiply(const std::array<double, 4>& a, const std::array<double, 4>& b);
// Rotation vector (axis * angle, |.| <= pi) of a unit quaternion.
std::array<double, 3> rotation_vector(const std::array<double, 4>& q);

}  // namespace fluxvla::sim
