// ThreadPool: a fixed set of worker threads for data-parallel loops (joints of a trajectory,
// images of a batch) and background tasks.
//
// parallel_for(n, fn) runs fn(i) for i in [0, n) on the workers and the calling thread and
// returns when all are done. It does not allocate: the callable is referenced, not copied, so it
// is usable on a real-time path once the pool exists (threads are created in the constructor).
// If calls throw, the first exception is rethrown in the caller after every index has finished.
// One parallel_for runs at a time; concurrent callers wait their turn. Calling parallel_for from
// inside fn deadlocks-free by running the inner loop inline (the nested call is serialized).
// submit(fn) queues a task and returns a future (allocates; not for real-time paths).
// The destructor finishes queued tasks, then joins.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <vector>

namespace fluxvla {

class ThreadPool {
 public:
  // `num_threads` workers (0 = none: everything runs on the caller).
  explicit ThreadPool(size_t num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  size_t num_threads() const { return workers_.size(); }

  template <class Fn>
  void parallel_for(size_t n, Fn&& fn) {
    auto trampoline = [](void* ctx, size_t i) { (*static_cast<std::remove_reference_t<Fn>*>(ctx))(i); };
    run_loop(n, trampoline, const_cast<void*>(static_cast<const void*>(&fn)));
  }

  std::future<void> submit(std::function<void()> task);

 private:
  using LoopBody = void (*)(void*, size_t);
  void run_loop(size_t n, LoopBody body, void* ctx);
  void worker_main();
  void work_on_loop();

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable loop_done_;
  std::mutex loop_serial_;  // one parallel_for at a time
  bool stopping_ = false;

  // Current loop (guarded by mutex_ for publication; indices claimed atomically).
  uint64_t loop_generation_ = 0;
  LoopBody loop_body_ = nullptr;
  void* loop_ctx_ = nullptr;
  size_t loop_n_ = 0;
  std::atomic<size_t> loop_next_{0};
  size_t loop_active_workers_ = 0;
  std::exception_ptr loop_error_;
  std::mutex error_mutex_;

  std::deque<std::packaged_task<void()>> tasks_;
};

}  // namespace fluxvla
