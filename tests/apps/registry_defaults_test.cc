// Every type that register_all_modules (apps/fluxvla/modules.cc) registers constructs from its
// defaults (STYLE.md 9): the `{type: X}` block plus only what its required options need
// (kRequired), resolved, round-tripped through YAML, resolved again to the same block, and built
// with the run-time arguments its owner passes, then used once where that is cheap. A new
// category without a builder here, or a new type whose required options are not listed, fails
// this test by name, so the table cannot silently fall behind the registry.
#include <torch/torch.h>

#include <functional>
#include <map>
#include <set>
#include <string>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/data/lerobot/writer.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/source.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/tokenizers/tokenizer.h"
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/policies/flow_head.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/train/optimization.h"
#include "modules.h"
#include "policy_fixtures.h"
#include "test_support.h"

namespace fluxvla {
namespace {

// A two-episode LeRobot dataset (state, action, one 32x32 camera) for the Dataset types.
void write_tiny_dataset(const std::filesystem::path& root) {
  std::vector<data::lerobot::FeatureSpec> features(3);
  features[0].key = "observation.state";
  features[0].dtype = "float32";
  features[0].shape = {3};
  features[1] = features[0];
  features[1].key = "action";
  features[2].key = "observation.images.top";
  features[2].dtype = "video";
  features[2].shape = {32, 32, 3};
  data::lerobot::LeRobotWriterOptions options;
  options.fps = 10;
  auto writer = data::lerobot::LeRobotDatasetWriter::create(root, features, options);
  for (int episode = 0; episode < 2; ++episode) {
    for (int frame = 0; frame < 6; ++frame) {
      Sample s;
      const float v = static_cast<float>(episode * 10 + frame);
      s.set("observation.state", Array::from_vector<float>({v, v + 1, v + 2}, {3}));
      s.set("action", Array::from_vector<float>({-v, v, 0.5f * v}, {3}));
      Array img = Array::zeros(DType::kUInt8, {32, 32, 3});
      for (auto& px : img.mutable_span<uint8_t>()) px = static_cast<uint8_t>(30 + 20 * frame);
      s.set("observation.images.top", img);
      s.set("task", "pick the cube");
      writer->add_frame(s);
    }
    writer->save_episode();
  }
}

class RegistryDefaultsTest : public testing::FluxvlaTest {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir();
    write_tiny_dataset(dir_->path() / "tiny");
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string dataset_root() { return (dir_->path() / "tiny").string(); }
  static testing::TempDir* dir_;
};
testing::TempDir* RegistryDefaultsTest::dir_ = nullptr;

// The minimum each type with required options needs ("Category/Type" -> YAML map entries).
std::map<std::string, std::string> required_values(const std::string& dataset_root) {
  const std::string bpe = testing::source_path("assets/tokenizers/tiny_bpe").string();
  const std::string sp = testing::source_path("assets/tokenizers/tiny_sp/tokenizer.model").string();
  const std::string lerobot = "{type: LeRobotDataset, root: " + dataset_root + "}";
  return {
      {"Dataset/LeRobotDataset", "root: " + dataset_root},
      {"Dataset/ConcatDatasets", "datasets: [" + lerobot + ", " + lerobot + "]"},
      {"Dataset/BalancedDatasets", "datasets: [" + lerobot + ", " + lerobot + "]"},
      {"Tokenizer/ByteLevelBPE", "tokenizer_path: " + bpe},
      {"Tokenizer/SentencePiece", "model_path: " + sp},
      {"Transform/CenterCrop", "size: [16, 16]"},
      {"Transform/RandomCrop", "size: [16, 16]"},
      {"Transform/Normalize", "modes: {action: mean_std}"},
      {"Transform/PadDim", "dims: {action: 8}"},
      {"Transform/RenameKeys", "mapping: {observation.images.top: observation.images.agentview}"},
      {"Transform/SelectKeys", "keys: [action]"},
      {"Transform/ConcatKeys", "keys: [observation.state, action], out: observation.state"},
      {"Evaluator/SimEvaluator", "tasks: [lift_cube]"},
      {"Evaluator/EnvBridgeEvaluator", "endpoint: tcp://127.0.0.1:5600"},
      {"Transform/Tokenize", "tokenizer: {type: ByteLevelBPE, tokenizer_path: " + bpe + "}"},
      {"Task/TabletopTask",
       "name: t, instructions: [lift it], regions: {r: {x: [0, 0.05], y: [0, 0.05]}}, objects: [{name: cube, "
       "region: "
       "r}], goal: [{predicate: Lifted, object: cube}], expert: [{kind: lift, object: cube}]"},
      {"Task/AlohaTask", "name: a, instructions: [hand it over]"},
  };
}

using Builder = std::function<void(const Registry&, const ConfigValue& resolved, const std::string& path)>;

// How each category's owner builds its children (the run-time arguments), and one cheap use.
std::map<std::string, Builder> builders(const std::shared_ptr<const data::NormalizationStats>& stats) {
  using models::testing_fixtures::tiny_batch;
  using models::testing_fixtures::tiny_env;
  std::map<std::string, Builder> b;
  b["Collator"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto collator = r.build<data::Collator>(c, path);
    Sample s;
    s.set("task", "pick");
    EXPECT_EQ(collator->collate({s, s}).strings("task").size(), 2u);
  };
  b["Dataset"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto source = r.build<data::SampleSource>(c, path);
    EXPECT_GE(source->size(), 12);
    EXPECT_EQ(source->fps(), 10);
    EXPECT_TRUE(source->get({0, 0, 0}).contains("frame_index"));
  };
  b["Evaluator"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    EXPECT_NE(r.build<eval::Evaluator>(c, path), nullptr);
  };
  b["FlowHead"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    EXPECT_NE(r.build<models::FlowHead>(c, path, models::FlowHeadGeometry{5, 4, 32, 0}), nullptr);
  };
  b["Optimizer"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto factory = r.build<train::Optimizer>(c, path);
    models::ParameterGroup group;
    group.names = {"w"};
    group.params = {torch::zeros({3}, torch::requires_grad())};
    EXPECT_NE(factory->make({group}), nullptr);
    EXPECT_GT(factory->base_lr(), 0);
  };
  b["PostProcessor"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto processor = r.build<postprocess::PostProcessor>(c, path, postprocess::TrajectoryLayout{10, 3});
    postprocess::Trajectory out;
    const auto ref = postprocess::Trajectory::zeros(10, 3, 0.0, 0.05, false);
    EXPECT_TRUE(processor->process(ref, &out).ok());
  };
  b["Scheduler"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto scheduler = r.build<train::Scheduler>(c, path, int64_t{100});
    for (int64_t step : {0, 50, 99}) EXPECT_TRUE(std::isfinite(scheduler->factor(step))) << step;
  };
  b["TextEncoder"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    EXPECT_NE(r.build<models::TextEncoder>(c, path, models::TextGeometry{50, 6, 32}), nullptr);
  };
  b["Task"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto task = r.build<sim::Task>(c, path);
    sim::EnvOptions no_cameras;
    no_cameras.cameras = std::vector<std::string>{};
    auto env = task->make_env(no_cameras);
    env->reset(0);
    EXPECT_FALSE(env->step(std::vector<double>(static_cast<size_t>(task->info().action_dim), 0.0)).done);
  };
  b["Tokenizer"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto tokenizer = r.build<data::Tokenizer>(c, path);
    EXPECT_FALSE(tokenizer->encode("pick the cube").empty());
  };
  b["Transform"] = [stats](const Registry& r, const ConfigValue& c, const std::string& path) {
    EXPECT_NE(r.build<data::Transform>(c, path, data::TransformEnv{stats}), nullptr);
  };
  b["VisionEncoder"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    EXPECT_NE(r.build<models::VisionEncoder>(c, path, models::ImageGeometry{224, 224, 3}), nullptr);
  };
  b["VLA"] = [](const Registry& r, const ConfigValue& c, const std::string& path) {
    auto model = r.build<models::VLA>(c, path, tiny_env());
    model->eval();
    const torch::Tensor chunk = model->predict_action(tiny_batch(2, 1), {});
    EXPECT_EQ(chunk.sizes(), (std::vector<int64_t>{2, 5, 4}));
  };
  return b;
}

TEST_F(RegistryDefaultsTest, EveryRegisteredTypeBuildsFromItsDefaults) {
  Registry registry;
  app::register_all_modules(&registry);
  const std::map<std::string, std::string> required = required_values(dataset_root());
  // Statistics for Normalize, from a source with the keys a training config would window.
  auto source = registry.build<data::SampleSource>(
      parse_yaml("{type: LeRobotDataset, root: " + dataset_root() +
                 ", delta_timestamps: {observation.state: [0.0]}, action_horizon: 4}"),
      "data.dataset");
  const auto stats = std::make_shared<const data::NormalizationStats>(data::compute_statistics(*source));
  ASSERT_FALSE(stats->empty()) << stats->to_json();
  const std::map<std::string, Builder> build = builders(stats);
  std::set<std::string> used_required;
  int64_t built = 0;
  for (const CategoryInfo& category : registry.categories()) {
    if (category.types.empty()) continue;  // a documented category nothing implements yet
    const auto builder = build.find(category.name);
    if (builder == build.end()) {
      ADD_FAILURE() << "category " << category.name << " has types but no builder in this test: add one";
      continue;
    }
    for (const std::string& type : category.types) {
      const std::string key = category.name + "/" + type;
      SCOPED_TRACE(key);
      std::string yaml = "{type: " + type;
      if (const auto it = required.find(key); it != required.end()) {
        yaml += ", " + it->second;
        used_required.insert(key);
      }
      const ConfigValue block = parse_yaml(yaml + "}", key);
      for (const OptionSpec& o : registry.type(category.name, type).options) {
        if (o.required) {
          EXPECT_NE(block.find(o.name), nullptr)
              << key << ": required option '" << o.name << "' has no value in required_values()";
        }
      }
      try {
        const ConfigValue resolved = registry.resolve(category.name, block, "test");
        const ConfigValue reparsed = parse_yaml(to_yaml(resolved));
        EXPECT_EQ(reparsed, resolved) << to_yaml(reparsed) << "\n---\n" << to_yaml(resolved);
        const ConfigValue again = registry.resolve(category.name, reparsed, "test");
        EXPECT_EQ(again, resolved) << to_yaml(again) << "\n---\n" << to_yaml(resolved);
        builder->second(registry, resolved, "test");
        ++built;
      } catch (const std::exception& e) {
        ADD_FAILURE() << key << " does not build from its defaults: " << e.what();
      }
    }
  }
  for (const auto& [key, _] : required) {
    EXPECT_EQ(used_required.count(key), 1u) << key << " is listed in required_values() but not registered";
  }
  EXPECT_GE(built, 39);  // the 39 types registered when this test was written
}

}  // namespace
}  // namespace fluxvla
