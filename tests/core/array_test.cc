#include "fluxvla/core/array.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class ArrayTest : public testing::FluxvlaTest {};

TEST_F(ArrayTest, ZerosOwnsAlignedZeroedMemory) {
  Array a = Array::zeros(DType::kFloat32, {3, 4});
  EXPECT_EQ(a.numel(), 12);
  EXPECT_EQ(a.nbytes(), 48u);
  EXPECT_EQ(a.ndim(), 2u);
  EXPECT_EQ(a.dim(-1), 4);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(a.raw()) % 64, 0u);
  for (float v : a.span<float>()) EXPECT_EQ(v, 0.0f);
  EXPECT_EQ(a.describe(), "float32[3, 4]");
}

TEST_F(ArrayTest, TypedAccessChecksDtypeAndBounds) {
  Array a = Array::from_vector<int64_t>({1, 2, 3, 4, 5, 6}, {2, 3});
  EXPECT_EQ((a.at<int64_t>({1, 2})), 6);
  a.mutable_at<int64_t>({0, 1}) = 20;
  EXPECT_EQ(a.span<int64_t>()[1], 20);
  FLUXVLA_EXPECT_THROW_WITH(a.span<float>(), InvalidArgument, "span<float32>", "int64[2, 3]");
  FLUXVLA_EXPECT_THROW_WITH((a.at<int64_t>({2, 0})), InvalidArgument, "index 2 out of range for axis 0");
  FLUXVLA_EXPECT_THROW_WITH((a.at<int64_t>({0})), InvalidArgument, "1 entries", "2 array");
  FLUXVLA_EXPECT_THROW_WITH(a.dim(2), InvalidArgument, "axis 2");
  FLUXVLA_EXPECT_THROW_WITH(Array::from_vector<float>({1, 2, 3}, {2, 2}), InvalidArgument, "3 values",
                            "[2, 2]");
  FLUXVLA_EXPECT_THROW_WITH(Array::zeros(DType::kFloat32, {2, -1}), InvalidArgument, "negative extent");
}

TEST_F(ArrayTest, CopiesShareAndCopyIsDeep) {
  Array a = Array::from_vector<float>({1, 2, 3, 4}, {4});
  Array shallow = a;
  Array deep = a.copy();
  a.mutable_span<float>()[0] = 9;
  EXPECT_EQ(shallow.span<float>()[0], 9);
  EXPECT_EQ(deep.span<float>()[0], 1);
  EXPECT_FALSE(a.equals(deep));
  EXPECT_TRUE(a.equals(shallow));
}

TEST_F(ArrayTest, BorrowKeepsOwnerAliveAndReadonlyRejectsWrites) {
  auto buffer = std::make_shared<std::vector<float>>(std::vector<float>{1, 2, 3, 4, 5, 6});
  Array view = Array::borrow_readonly(buffer->data(), DType::kFloat32, {2, 3}, buffer);
  std::weak_ptr<std::vector<float>> weak = buffer;
  buffer.reset();
  EXPECT_FALSE(weak.expired());
  EXPECT_EQ((view.at<float>({1, 0})), 4.0f);
  EXPECT_TRUE(view.is_readonly());
  FLUXVLA_EXPECT_THROW_WITH(view.raw_mutable(), InvalidArgument, "read-only");
  FLUXVLA_EXPECT_THROW_WITH((view.mutable_at<float>({0, 0})), InvalidArgument, "read-only");
  view = Array();
  EXPECT_TRUE(weak.expired());
  FLUXVLA_EXPECT_THROW_WITH(Array::borrow(nullptr, DType::kUInt8, {3}), InvalidArgument, "null data");
}

TEST_F(ArrayTest, ReshapeAndSliceShareBytes) {
  Array a = Array::from_vector<int32_t>({0, 1, 2, 3, 4, 5}, {6});
  Array r = a.reshape({-1, 2});
  EXPECT_EQ(r.shape(), (Shape{3, 2}));
  Array s = r.slice(1, 3);
  EXPECT_EQ(s.shape(), (Shape{2, 2}));
  EXPECT_EQ((s.at<int32_t>({0, 0})), 2);
  s.mutable_at<int32_t>({1, 1}) = 50;
  EXPECT_EQ(a.span<int32_t>()[5], 50);
  FLUXVLA_EXPECT_THROW_WITH(a.reshape({4, 2}), InvalidArgument, "cannot view int32[6] as [4, 2]");
  FLUXVLA_EXPECT_THROW_WITH(a.reshape({-1, -1}), InvalidArgument, "more than one -1");
  FLUXVLA_EXPECT_THROW_WITH(r.slice(2, 4), InvalidArgument, "slice [2, 4)");
  FLUXVLA_EXPECT_THROW_WITH(Array::scalar(1.0f).slice(0, 1), InvalidArgument, "0-d");
  EXPECT_EQ(r.slice(3, 3).numel(), 0);
}

TEST_F(ArrayTest, ScalarsAndBools) {
  Array s = Array::scalar<int64_t>(7);
  EXPECT_EQ(s.ndim(), 0u);
  EXPECT_EQ(s.numel(), 1);
  EXPECT_EQ(s.at<int64_t>({}), 7);
  Array b = Array::from_bools({true, false, true}, {3});
  EXPECT_EQ(b.dtype(), DType::kBool);
  EXPECT_TRUE(b.span<bool>()[2]);
}

TEST_F(ArrayTest, ConversionBetweenDtypes) {
  Array a = Array::from_vector<float>({-1.5f, 0.0f, 2.25f, 300.0f}, {2, 2});
  Array h = a.to(DType::kFloat16);
  EXPECT_EQ(h.dtype(), DType::kFloat16);
  EXPECT_EQ(h.shape(), a.shape());
  EXPECT_EQ(h.value_as_double(2), 2.25);
  Array i = a.to(DType::kInt32);
  EXPECT_EQ(i.span<int32_t>()[0], -1);  // truncation toward zero, as numpy astype
  Array b = a.to(DType::kBool);
  EXPECT_EQ(b.span<bool>()[1], false);
  EXPECT_EQ(b.span<bool>()[3], true);
  EXPECT_EQ(a.to(DType::kBFloat16).to(DType::kFloat32).span<float>()[3], 300.0f);
  FLUXVLA_EXPECT_THROW_WITH(a.value_as_double(4), InvalidArgument, "flat index 4");
}

TEST_F(ArrayTest, DefaultIsEmptyFloat) {
  Array a;
  EXPECT_EQ(a.numel(), 0);
  EXPECT_EQ(a.shape(), (Shape{0}));
  EXPECT_TRUE(a.span<float>().empty());
}

}  // namespace
}  // namespace fluxvla
