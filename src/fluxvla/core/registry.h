// Registry: type-keyed construction of every configurable component (DESIGN.md section 4).
//
// A category (Transform, Head, PostProcessor, ...) is a base class with
//   static constexpr std::string_view kRegistryCategory = "Transform";
// and optionally `using BuildArgs = std::tuple<A, B>;` for run-time arguments its owner passes
// to every implementation (e.g. dimensions known only after the dataset is opened).
// An implementation has `struct Options` (see options.h) and a constructor
//   Impl(Options options, const BuildContext& ctx, A a, B b)   or   Impl(Options options, A a, B b)
//
// Registration is explicit: each module exposes `void register_<module>(Registry&)` that declares
// its categories and adds its types; the application and tests call it. Nothing registers
// itself through static initializers (those are dropped from static libraries).
//
// Construction from config:
//   Registry::resolve(category, config, path) validates a `{type: Name, ...}` block and returns
//   it with every option filled in (defaults included, nested components resolved). That resolved
//   block is what runs save, and building from it gives the same object.
//   Registry::build<Base>(config, path, args...) resolves and constructs. Owners build their own
//   children from Component<Child> options: ctx.registry.build(options.head, args...).
// Errors (ConfigError) name the config path: unknown keys with "did you mean", wrong types with
// the expected type, unknown types with the registered list, missing `type`.
//
// Thread-safety: registration is not thread-safe; once populated, all const methods may be
// called concurrently.
// Copy and move: a Registry is a value. Its entries hold no pointer to the registry that made
// them, so a copy (or a moved-to registry) resolves and builds through itself, independently of
// the original's lifetime; adding types to a copy does not change the original.
#pragma once

#include <algorithm>
#include <any>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <typeindex>
#include <vector>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/options.h"

namespace fluxvla {

class Registry;

// Passed to every constructor: the registry (to build children) and the component's path.
struct BuildContext {
  const Registry& registry;
  std::string path;
};

namespace internal {
template <class Base, class = void>
struct build_args {
  using type = std::tuple<>;
};
template <class Base>
struct build_args<Base, std::void_t<typename Base::BuildArgs>> {
  using type = typename Base::BuildArgs;
};

template <class Base, class Tuple>
struct factory_of;
template <class Base, class... Args>
struct factory_of<Base, std::tuple<Args...>> {
  using type =
      std::function<std::unique_ptr<Base>(const ConfigValue& resolved, const BuildContext&, Args...)>;
};
}  // namespace internal

template <class Base>
using BuildArgsOf = typename internal::build_args<Base>::type;
template <class Base>
using FactoryOf = typename internal::factory_of<Base, BuildArgsOf<Base>>::type;

// One registered implementation, as `fluxvla registry` shows it.
struct TypeInfo {
  std::string category;
  std::string name;
  std::string doc;
  std::vector<OptionSpec> options;
};

struct CategoryInfo {
  std::string name;
  std::string doc;
  std::string owner;               // the layer that defines the base class (core, data, models, ...)
  bool declared = false;           // a base class is bound (some module was registered)
  std::vector<std::string> types;  // sorted
};

class Registry {
 public:
  // Starts with the standard category names of DESIGN.md section 4 (Dataset, Transform, ...),
  // documented but not yet bound to a base class.
  Registry();

  // Binds `Base` to its category (creating the category if it is not a standard one).
  // Declaring the same category with another base type throws Error.
  template <class Base>
  void declare_category(std::string doc = "", std::string owner = "") {
    declare_category_impl(std::string(Base::kRegistryCategory), std::type_index(typeid(Base)), std::move(doc),
                          std::move(owner));
  }

  // Adds implementation `Impl` of `Base` under `name`. Throws Error if the category was not
  // declared with `Base` or the name is taken.
  template <class Base, class Impl>
  void add(std::string name, std::string doc) {
    using Options = typename Impl::Options;
    add_impl<Base, Options>(
        std::move(name), std::move(doc),
        [](Options options, const BuildContext& ctx, auto&&... args) -> std::unique_ptr<Base> {
          if constexpr (std::is_constructible_v<Impl, Options, const BuildContext&, decltype(args)...>) {
            return std::make_unique<Impl>(std::move(options), ctx, std::forward<decltype(args)>(args)...);
          } else {
            return std::make_unique<Impl>(std::move(options), std::forward<decltype(args)>(args)...);
          }
        });
  }

  // Validates a `{type: Name, ...}` block of `category` and returns it fully resolved.
  ConfigValue resolve(std::string_view category, const ConfigValue& config, const std::string& path) const;

  // Resolves and builds. `args` must match Base::BuildArgs. Exceptions thrown while constructing
  // are prefixed with "<path> (<type>)".
  template <class Base, class... Args>
  std::unique_ptr<Base> build(const ConfigValue& config, const std::string& path, Args&&... args) const {
    const ConfigValue resolved = resolve(Base::kRegistryCategory, config, path);
    return build_resolved<Base>(resolved, path, std::forward<Args>(args)...);
  }

  // Builds a nested component that an owner's options already resolved.
  template <class Base, class... Args>
  std::unique_ptr<Base> build(const Component<Base>& component, Args&&... args) const {
    if (!component.is_set()) {
      throw ConfigError(fmt::format("{}: no {} configured (a map with `type:` is required)", component.path,
                                    Base::kRegistryCategory));
    }
    return build_resolved<Base>(component.config, component.path, std::forward<Args>(args)...);
  }

  std::vector<CategoryInfo> categories() const;  // sorted by name
  // Throws ConfigError listing the categories when `category` is unknown.
  const CategoryInfo& category(std::string_view category) const;
  // Throws ConfigError listing the category's types when `name` is unknown.
  const TypeInfo& type(std::string_view category, std::string_view name) const;

 private:
  struct Entry {
    TypeInfo info;
    // Takes the registry it runs in instead of capturing one: a copied Registry must resolve
    // nested components through itself, never through (a possibly destroyed) original.
    std::function<ConfigValue(const Registry&, const ConfigValue&, const std::string&)> resolve_options;
    std::any factory;  // FactoryOf<Base>
  };
  struct Category {
    CategoryInfo info;
    std::optional<std::type_index> base;
    std::map<std::string, Entry, std::less<>> entries;
  };

  void declare_category_impl(std::string name, std::type_index base, std::string doc, std::string owner);
  Category& category_for_add(std::string_view name, std::type_index base, const std::string& type_name);
  const Entry& entry_for(std::string_view category, const ConfigValue& config, const std::string& path,
                         std::string* type_name) const;

  template <class Base, class Options, class Make>
  void add_impl(std::string name, std::string doc, Make make) {
    Category& cat = category_for_add(Base::kRegistryCategory, std::type_index(typeid(Base)), name);
    Entry entry;
    entry.info = {cat.info.name, name, std::move(doc), describe_options<Options>()};
    entry.resolve_options = [](const Registry& self, const ConfigValue& config, const std::string& path) {
      ParseContext ctx{&self};
      return dump_options(parse_options<Options>(config, path, ctx, {"type"}));
    };
    entry.factory = make_factory<Base, Options>(make, std::type_identity<BuildArgsOf<Base>>{});
    cat.entries.emplace(name, std::move(entry));
    cat.info.types.push_back(name);
    std::sort(cat.info.types.begin(), cat.info.types.end());
  }

  template <class Base, class Options, class Make, class... Args>
  FactoryOf<Base> make_factory(Make make, std::type_identity<std::tuple<Args...>>) {
    return [make](const ConfigValue& resolved, const BuildContext& ctx, Args... args) {
      ParseContext pctx{&ctx.registry};
      Options options = parse_options<Options>(resolved, ctx.path, pctx, {"type"});
      return make(std::move(options), ctx, std::forward<Args>(args)...);
    };
  }

  template <class Base, class... Args>
  std::unique_ptr<Base> build_resolved(const ConfigValue& resolved, const std::string& path,
                                       Args&&... args) const {
    std::string type_name;
    const Entry& entry = entry_for(Base::kRegistryCategory, resolved, path, &type_name);
    const auto* factory = std::any_cast<FactoryOf<Base>>(&entry.factory);
    if (factory == nullptr) {
      throw Error(fmt::format("{}: {} '{}' was registered with a different base class", path,
                              Base::kRegistryCategory, type_name));
    }
    BuildContext ctx{*this, path};
    try {
      return (*factory)(resolved, ctx, std::forward<Args>(args)...);
    } catch (Error& e) {
      e.add_context(fmt::format("building {} ({})", path.empty() ? "<root>" : path, type_name));
      throw;
    }
  }

  std::map<std::string, Category, std::less<>> categories_;
};

}  // namespace fluxvla
