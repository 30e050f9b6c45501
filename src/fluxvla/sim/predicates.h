// Goal predicates over a simulated state (LIBERO's definitions, issue 14), evaluated on mjData
// after mj_forward / mj_step (positions, orientations and the contact list are current).
//
//   On(a, b)        a's centre is above b's centre, a touches b, and their centres are within
//                   `xy_tolerance` (default 0.03 m) in the horizontal plane.
//   In(a, c)        a's centre lies inside container c's inner box (the bin's walls; a margin of
//                   `margin`, default 0.005 m, inside the walls; between its floor and wall top).
//   Lifted(a)       a's centre is at least `height` (default 0.05 m) above its height at reset.
//   Grasped(a)      both finger pads of the arm touch a.
//   Upright(a)      a's body z axis is within `angle` (default 0.26 rad ~ 15 degrees) of world z.
//   Open(j)/Closed(j)  articulated joint j (a drawer slide or lid hinge) is beyond `fraction`
//                   (Open default 0.75) / within `fraction` (Closed default 0.05) of its range
//                   from the closed end (the lower limit).
// Objects and containers are named bodies (scene.h); a predicate is bound once to a model
// (ids resolved, names checked with "did you mean"), then evaluated any number of times.
// Thread-safety: a bound predicate is immutable; evaluate() only reads mjData.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/sim/mujoco_handles.h"

namespace fluxvla::sim {

enum class PredicateKind { kOn, kIn, kLifted, kGrasped, kUpright, kOpen, kClosed };

}  // namespace fluxvla::sim

namespace fluxvla {
template <>
struct EnumTraits<sim::PredicateKind> {
  static std::vector<std::pair<sim::PredicateKind, std::string_view>> names() {
    return {{sim::PredicateKind::kOn, "On"},           {sim::PredicateKind::kIn, "In"},
            {sim::PredicateKind::kLifted, "Lifted"},   {sim::PredicateKind::kGrasped, "Grasped"},
            {sim::PredicateKind::kUpright, "Upright"}, {sim::PredicateKind::kOpen, "Open"},
            {sim::PredicateKind::kClosed, "Closed"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::sim {

// One predicate as written in a task config: {predicate: On, object: cube, target: plate}.
struct PredicateSpec {
  PredicateKind predicate = PredicateKind::kLifted;
  std::string object;     // the body (On, In, Lifted, Grasped, Upright) or joint (Open, Closed)
  std::string target;     // On: the body below; In: the container body; else unused
  double threshold = -1;  // the kind's parameter (m, rad or fraction); < 0: the kind's default

  template <class V>
  void visit(V& v) {
    v.field("predicate", &predicate, "On | In | Lifted | Grasped | Upright | Open | Closed.");
    v.field("object", &object, "Body name (On, In, Lifted, Grasped, Upright) or joint name (Open, Closed).");
    v.field("target", &target, "On: the supporting body; In: the container body.");
    v.field("threshold", &threshold,
            "xy_tolerance (On, m), margin (In, m), height (Lifted, m), angle (Upright, rad), fraction "
            "(Open / Closed); < 0 = the default.");
  }
  void validate() const;
  std::string describe() const;  // "On(cube, plate)"
};

// Geometry of a container for In: inner half extents and wall height in its body frame.
struct ContainerShape {
  std::array<double, 3> inner_half = {0.07, 0.07, 0.05};  // x, y half extents; wall height
};

struct ArmContacts {
  std::array<int, 2> pad_geoms = {-1, -1};  // for Grasped
};

class BoundPredicate {
 public:
  // Resolves names in `model`; throws InvalidArgument naming the predicate and the unknown name.
  BoundPredicate(const PredicateSpec& spec, const mjModel* model, const ArmContacts& arm,
                 const std::vector<std::pair<std::string, ContainerShape>>& containers);

  // `initial_z`: each body's height at reset (mjData::xpos z), indexed by body id (for Lifted).
  bool evaluate(const mjModel* model, const mjData* data, const std::vector<double>& initial_z) const;
  const PredicateSpec& spec() const { return spec_; }

 private:
  PredicateSpec spec_;
  int body_ = -1, target_ = -1, joint_ = -1;
  ContainerShape container_;
  ArmContacts arm_;
  double threshold_ = 0;
};

// True when a geom of body `a` touches a geom of body `b` in the current contact list.
bool bodies_touch(const mjModel* model, const mjData* data, int body_a, int body_b);
// True when geom `g` touches any geom of body `b`.
bool geom_touches_body(const mjModel* model, const mjData* data, int geom, int body);

}  // namespace fluxvla::sim
