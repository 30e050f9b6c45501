#include "fluxvla/data/data.h"

#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/source.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/transforms.h"
#include "fluxvla/data/tokenizers/tokenizers.h"

namespace fluxvla {

void register_data(Registry& registry) {
  data::register_collators(registry);
  data::register_sources(registry);
  data::register_tokenizers(registry);
  registry.declare_category<data::Transform>(
      "Sample transforms: one ordered list per experiment, run identically at training and inference time.",
      "data");
  data::register_key_transforms(registry);
  data::register_state_transforms(registry);
  data::register_image_transforms(registry);
  data::register_text_transforms(registry);
}

}  // namespace fluxvla
