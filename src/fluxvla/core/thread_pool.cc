#include "fluxvla/core/thread_pool.h"

namespace fluxvla {
namespace {
thread_local bool t_inside_loop = false;
}  // namespace

ThreadPool::ThreadPool(size_t num_threads) {
  workers_.reserve(num_threads);
  for (size_t i = 0; i < num_threads; ++i) workers_.emplace_back([this] { worker_main(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  for (auto& t : workers_) t.join();
}

std::future<void> ThreadPool::submit(std::function<void()> task) {
  std::packaged_task<void()> packaged(std::move(task));
  std::future<void> future = packaged.get_future();
  if (workers_.empty()) {
    packaged();
    return future;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    tasks_.push_back(std::move(packaged));
  }
  wake_.notify_one();
  return future;
}

void ThreadPool::work_on_loop() {
  for (;;) {
    const size_t i = loop_next_.fetch_add(1, std::memory_order_relaxed);
    if (i >= loop_n_) return;
    try {
      loop_body_(loop_ctx_, i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex_);
      if (!loop_error_) loop_error_ = std::current_exception();
    }
  }
}

void ThreadPool::run_loop(size_t n, LoopBody body, void* ctx) {
  if (n == 0) return;
  if (workers_.empty() || n == 1 || t_inside_loop) {
    for (size_t i = 0; i < n; ++i) body(ctx, i);
    return;
  }
  std::lock_guard<std::mutex> serial(loop_serial_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    loop_body_ = body;
    loop_ctx_ = ctx;
    loop_n_ = n;
    loop_next_.store(0, std::memory_order_relaxed);
    loop_error_ = nullptr;
    loop_active_workers_ = workers_.size();
    ++loop_generation_;
  }
  wake_.notify_all();
  t_inside_loop = true;
  work_on_loop();
  t_inside_loop = false;
  std::unique_lock<std::mutex> lock(mutex_);
  loop_done_.wait(lock, [this] { return loop_active_workers_ == 0; });
  loop_body_ = nullptr;
  if (loop_error_) {
    std::exception_ptr error = loop_error_;
    loop_error_ = nullptr;
    lock.unlock();
    std::rethrow_exception(error);
  }
}

void ThreadPool::worker_main() {
  uint64_t seen_generation = 0;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [&] { return stopping_ || loop_generation_ != seen_generation || !tasks_.empty(); });
    if (loop_generation_ != seen_generation) {
      seen_generation = loop_generation_;
      lock.unlock();
      t_inside_loop = true;
      work_on_loop();
      t_inside_loop = false;
      lock.lock();
      if (--loop_active_workers_ == 0) loop_done_.notify_one();
      continue;
    }
    if (!tasks_.empty()) {
      std::packaged_task<void()> task = std::move(tasks_.front());
      tasks_.pop_front();
      lock.unlock();
      task();
      lock.lock();
      continue;
    }
    if (stopping_) return;
  }
}

}  // namespace fluxvla
