#include "fluxvla/core/thread_pool.h"

#include <atomic>
#include <numeric>

#include "test_support.h"

namespace fluxvla {
namespace {

class ThreadPoolTest : public testing::FluxvlaTest {};

TEST_F(ThreadPoolTest, ParallelForVisitsEveryIndexOnce) {
  for (size_t threads : {0u, 1u, 3u}) {
    ThreadPool pool(threads);
    for (size_t n : {0u, 1u, 2u, 17u, 1000u}) {
      std::vector<std::atomic<int>> hits(n);
      pool.parallel_for(n, [&](size_t i) { hits[i].fetch_add(1); });
      for (size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "threads " << threads << " n " << n;
    }
  }
}

TEST_F(ThreadPoolTest, ManyConsecutiveLoops) {
  ThreadPool pool(2);
  std::atomic<long> total{0};
  for (int round = 0; round < 2000; ++round) {
    pool.parallel_for(12, [&](size_t i) { total += static_cast<long>(i); });
  }
  EXPECT_EQ(total.load(), 2000L * 66);
}

TEST_F(ThreadPoolTest, ExceptionsPropagateAfterAllIndicesFinish) {
  ThreadPool pool(2);
  std::atomic<int> done{0};
  EXPECT_THROW(pool.parallel_for(50,
                                 [&](size_t i) {
                                   done++;
                                   if (i == 7) throw InvalidArgument("bad index 7");
                                 }),
               InvalidArgument);
  EXPECT_EQ(done.load(), 50);
  // The pool stays usable.
  std::atomic<int> again{0};
  pool.parallel_for(10, [&](size_t) { again++; });
  EXPECT_EQ(again.load(), 10);
}

TEST_F(ThreadPoolTest, NestedParallelForRunsInline) {
  ThreadPool pool(2);
  std::atomic<int> count{0};
  pool.parallel_for(4, [&](size_t) { pool.parallel_for(5, [&](size_t) { count++; }); });
  EXPECT_EQ(count.load(), 20);
}

TEST_F(ThreadPoolTest, SubmitRunsTasksAndReportsExceptions) {
  ThreadPool pool(2);
  std::atomic<int> value{0};
  auto f1 = pool.submit([&] { value += 5; });
  auto f2 = pool.submit([] { throw IoError("disk full"); });
  f1.get();
  EXPECT_EQ(value.load(), 5);
  EXPECT_THROW(f2.get(), IoError);
  ThreadPool inline_pool(0);
  inline_pool.submit([&] { value += 1; }).get();
  EXPECT_EQ(value.load(), 6);
}

}  // namespace
}  // namespace fluxvla
