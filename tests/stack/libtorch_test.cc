// The libtorch stack: a real matmul agrees with a naive one, and the BLAS that libtorch loaded
// is OpenBLAS (with Debian's reference BLAS a transformer step is ~15x slower; stack_notes.md).
#include <link.h>
#include <torch/torch.h>

#include <climits>
#include <cstdlib>
#include <string>
#include <vector>

#include "test_support.h"

namespace fluxvla {
namespace {

class LibtorchStackTest : public testing::FluxvlaTest {};

std::vector<std::string> loaded_libraries() {
  std::vector<std::string> out;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* data) {
        auto* libs = static_cast<std::vector<std::string>*>(data);
        if (info->dlpi_name && *info->dlpi_name) {
          char resolved[PATH_MAX];
          libs->push_back(realpath(info->dlpi_name, resolved) ? resolved : info->dlpi_name);
        }
        return 0;
      },
      &out);
  return out;
}

TEST_F(LibtorchStackTest, MatmulMatchesNaiveProduct) {
  torch::manual_seed(trace_seed(0));
  const auto a = torch::randn({64, 48}, torch::kFloat64);
  const auto b = torch::randn({48, 32}, torch::kFloat64);
  const auto c = torch::matmul(a, b);
  auto pa = a.accessor<double, 2>();
  auto pb = b.accessor<double, 2>();
  auto pc = c.accessor<double, 2>();
  double max_err = 0;
  for (int i = 0; i < 64; ++i) {
    for (int j = 0; j < 32; ++j) {
      double ref = 0;
      for (int k = 0; k < 48; ++k) ref += pa[i][k] * pb[k][j];
      max_err = std::max(max_err, std::abs(ref - pc[i][j]));
    }
  }
  EXPECT_LT(max_err, 1e-10);
}

TEST_F(LibtorchStackTest, BlasBehindLibtorchIsOpenBlas) {
  // Force a BLAS call so a lazily loaded backend is present.
  (void)torch::mm(torch::ones({8, 8}), torch::ones({8, 8}));
  bool openblas = false;
  std::string blas_libs;
  for (const auto& lib : loaded_libraries()) {
    if (lib.find("blas") != std::string::npos) blas_libs += "\n  " + lib;
    if (lib.find("openblas") != std::string::npos) openblas = true;
  }
  EXPECT_TRUE(openblas)
      << "libtorch is not using OpenBLAS; install libopenblas0-pthread (scripts/bootstrap). "
      << "BLAS libraries loaded:" << blas_libs;
}

TEST_F(LibtorchStackTest, AutogradGivesAnalyticGradient) {
  auto x = torch::tensor({1.0, 2.0, 3.0}, torch::requires_grad());
  auto y = (x * x).sum();
  y.backward();
  EXPECT_TRUE(torch::allclose(x.grad(), torch::tensor({2.0, 4.0, 6.0})));
}

}  // namespace
}  // namespace fluxvla
