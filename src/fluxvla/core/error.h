// One exception hierarchy for the whole engine, with context added while unwinding.
//
// Exceptions are for setup and misuse (STYLE.md 11); hot paths return status values instead.
// A boundary (CLI main, server request handler) catches fluxvla::Error and prints what().
// Context is prepended as the exception travels up: callers add what they were doing, so the
// final message reads outermost-first:
//   loading config 'configs/x.yaml': model.head.dim: expected int, got "abc"
#pragma once

#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>

namespace fluxvla {

class Error : public std::runtime_error {
 public:
  explicit Error(std::string message) : std::runtime_error(message), message_(std::move(message)) {}

  const char* what() const noexcept override { return message_.c_str(); }
  const std::string& message() const noexcept { return message_; }

  // Prepends "context: " to the message. Use as `catch (Error& e) { e.add_context(..); throw; }`
  // so the rethrown exception keeps its dynamic type.
  void add_context(const std::string& context) { message_ = context + ": " + message_; }

 private:
  std::string message_;
};

// A configuration or registry problem: names the file and config path.
class ConfigError : public Error {
 public:
  using Error::Error;
};

// A caller passed a value outside the contract (wrong dtype, shape, index, key).
class InvalidArgument : public Error {
 public:
  using Error::Error;
};

// An operating-system level failure (open, read, write, rename) naming the path and errno text.
class IoError : public Error {
 public:
  using Error::Error;
};

// A file's content is malformed (corrupt, truncated, unsupported feature): names file and part.
class FormatError : public Error {
 public:
  using Error::Error;
};

// Runs fn(); if it throws a fluxvla::Error, prepends context and rethrows the same type.
template <class Fn>
decltype(auto) with_context(const std::string& context, Fn&& fn) {
  try {
    return std::forward<Fn>(fn)();
  } catch (Error& e) {
    e.add_context(context);
    throw;
  }
}

}  // namespace fluxvla
