#include "fluxvla/core/config_path.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class ConfigPathTest : public testing::FluxvlaTest {};

TEST_F(ConfigPathTest, ParsesKeysAndIndices) {
  const ConfigPath p = ConfigPath::parse("a.b[2].c[0][1]");
  ASSERT_EQ(p.segments().size(), 6u);
  EXPECT_EQ(std::get<std::string>(p.segments()[0]), "a");
  EXPECT_EQ(std::get<size_t>(p.segments()[2]), 2u);
  EXPECT_EQ(std::get<size_t>(p.segments()[4]), 0u);
  EXPECT_EQ(std::get<size_t>(p.segments()[5]), 1u);
  EXPECT_EQ(p.to_string(), "a.b[2].c[0][1]");
  EXPECT_EQ(ConfigPath().to_string(), "<root>");
  EXPECT_EQ(ConfigPath().key("x").index(3).key("y").to_string(), "x[3].y");
}

TEST_F(ConfigPathTest, RejectsMalformedPaths) {
  for (const char* bad : {"", "a..b", "a.", ".a", "a[", "a[x]", "a[-1]", "a]", "[0]", "a[0]b"}) {
    EXPECT_THROW(ConfigPath::parse(bad), ConfigError) << bad;
  }
  FLUXVLA_EXPECT_THROW_WITH(ConfigPath::parse("a[x]"), ConfigError, "a[x]", "'x'");
}

}  // namespace
}  // namespace fluxvla
