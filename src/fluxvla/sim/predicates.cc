#include "fluxvla/sim/predicates.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

namespace {

const char* kind_name(PredicateKind k) {
  for (const auto& [kind, name] : EnumTraits<PredicateKind>::names()) {
    if (kind == k) return name.data();
  }
  return "?";
}

bool uses_joint(PredicateKind k) { return k == PredicateKind::kOpen || k == PredicateKind::kClosed; }
bool uses_target(PredicateKind k) { return k == PredicateKind::kOn || k == PredicateKind::kIn; }

double default_threshold(PredicateKind k) {
  switch (k) {
    case PredicateKind::kOn: return 0.03;
    case PredicateKind::kIn: return 0.005;
    case PredicateKind::kLifted: return 0.05;
    case PredicateKind::kGrasped: return 0;
    case PredicateKind::kUpright: return 0.26;
    case PredicateKind::kOpen: return 0.75;
    case PredicateKind::kClosed: return 0.05;
  }
  return 0;
}

}  // namespace

void PredicateSpec::validate() const {
  if (object.empty()) throw ConfigError("object: required (a body or joint name)");
  if (uses_target(predicate) && target.empty())
    throw ConfigError(fmt::format("target: {} needs a target body", kind_name(predicate)));
  if (!uses_target(predicate) && !target.empty())
    throw ConfigError(fmt::format("target: {} takes no target (got '{}')", kind_name(predicate), target));
  if ((predicate == PredicateKind::kOpen || predicate == PredicateKind::kClosed) && threshold > 1)
    throw ConfigError(fmt::format("threshold = {}: a fraction of the joint range must be <= 1", threshold));
}

std::string PredicateSpec::describe() const {
  return uses_target(predicate) ? fmt::format("{}({}, {})", kind_name(predicate), object, target)
                                : fmt::format("{}({})", kind_name(predicate), object);
}

bool geom_touches_body(const mjModel* model, const mjData* data, int geom, int body) {
  for (int i = 0; i < data->ncon; ++i) {
    const mjContact& c = data->contact[i];
    if (c.exclude != 0) continue;
    if ((c.geom[0] == geom && model->geom_bodyid[c.geom[1]] == body) ||
        (c.geom[1] == geom && model->geom_bodyid[c.geom[0]] == body)) {
      return true;
    }
  }
  return false;
}

bool bodies_touch(const mjModel* model, const mjData* data, int body_a, int body_b) {
  for (int i = 0; i < data->ncon; ++i) {
    const mjContact& c = data->contact[i];
    if (c.exclude != 0) continue;
    const int b1 = model->geom_bodyid[c.geom[0]], b2 = model->geom_bodyid[c.geom[1]];
    if ((b1 == body_a && b2 == body_b) || (b1 == body_b && b2 == body_a)) return true;
  }
  return false;
}

BoundPredicate::BoundPredicate(const PredicateSpec& spec, const mjModel* model, const ArmContacts& arm,
                               const std::vector<std::pair<std::string, ContainerShape>>& containers)
    : spec_(spec), arm_(arm) {
  const std::string what = "predicate " + spec.describe();
  threshold_ = spec.threshold >= 0 ? spec.threshold : default_threshold(spec.predicate);
  if (uses_joint(spec.predicate)) {
    joint_ = require_id(model, mjOBJ_JOINT, spec.object, what);
    if (model->jnt_type[joint_] != mjJNT_SLIDE && model->jnt_type[joint_] != mjJNT_HINGE)
      throw InvalidArgument(fmt::format("{}: joint '{}' is not a slide or hinge", what, spec.object));
  } else {
    body_ = require_id(model, mjOBJ_BODY, spec.object, what);
  }
  if (uses_target(spec.predicate)) target_ = require_id(model, mjOBJ_BODY, spec.target, what);
  if (spec.predicate == PredicateKind::kIn) {
    bool found = false;
    for (const auto& [name, shape] : containers) {
      if (name == spec.target) {
        container_ = shape;
        found = true;
      }
    }
    if (!found)
      throw InvalidArgument(fmt::format("{}: '{}' is not a container (a bin fixture)", what, spec.target));
  }
  if (spec.predicate == PredicateKind::kGrasped && (arm.pad_geoms[0] < 0 || arm.pad_geoms[1] < 0))
    throw InvalidArgument(fmt::format("{}: the scene has no gripper pads", what));
}

bool BoundPredicate::evaluate(const mjModel* model, const mjData* data,
                              const std::vector<double>& initial_z) const {
  const double* p = body_ >= 0 ? data->xpos + 3 * body_ : nullptr;
  switch (spec_.predicate) {
    case PredicateKind::kOn: {
      const double* q = data->xpos + 3 * target_;
      const double dx = p[0] - q[0], dy = p[1] - q[1];
      return p[2] > q[2] && std::sqrt(dx * dx + dy * dy) <= threshold_ &&
             bodies_touch(model, data, body_, target_);
    }
    case PredicateKind::kIn: {
      // The object's centre in the container's frame.
      const double* c = data->xpos + 3 * target_;
      const double* R = data->xmat + 9 * target_;
      const double d[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
      double local[3];
      for (int i = 0; i < 3; ++i) local[i] = R[i] * d[0] + R[3 + i] * d[1] + R[6 + i] * d[2];  // R^T d
      const auto& s = container_.inner_half;
      return std::fabs(local[0]) <= s[0] - threshold_ && std::fabs(local[1]) <= s[1] - threshold_ &&
             local[2] > 0 && local[2] < s[2];
    }
    case PredicateKind::kLifted: return p[2] >= initial_z[static_cast<size_t>(body_)] + threshold_;
    case PredicateKind::kGrasped:
      return geom_touches_body(model, data, arm_.pad_geoms[0], body_) &&
             geom_touches_body(model, data, arm_.pad_geoms[1], body_);
    case PredicateKind::kUpright: {
      const double z = data->xmat[9 * body_ + 8];  // body z axis . world z
      return z >= std::cos(threshold_);
    }
    case PredicateKind::kOpen:
    case PredicateKind::kClosed: {
      const double lo = model->jnt_range[2 * joint_], hi = model->jnt_range[2 * joint_ + 1];
      const double frac = (data->qpos[model->jnt_qposadr[joint_]] - lo) / (hi - lo);
      return spec_.predicate == PredicateKind::kOpen ? frac >= threshold_ : frac <= threshold_;
    }
  }
  return false;
}

}  // namespace fluxvla::sim
