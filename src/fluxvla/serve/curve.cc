#include "fluxvla/serve/curve.h"

#include <sys/stat.h>

#include <algorithm>
#include <fstream>

#include <fmt/format.h>

#include <zmq.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::serve {

namespace fs = std::filesystem;

namespace {

void set_key(void* socket, int option, const std::string& key, const char* what) {
  if (!is_z85_key(key)) throw InvalidArgument(fmt::format("{}: not a 40-character Z85 CURVE key", what));
  // 41 bytes: ZeroMQ reads a NUL-terminated Z85 key.
  if (zmq_setsockopt(socket, option, key.c_str(), key.size() + 1) != 0)
    throw InvalidArgument(fmt::format("{}: rejected by ZeroMQ: {}", what, zmq_strerror(zmq_errno())));
}

std::string trim(std::string s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t\r") - first + 1);
}

// Every key line of `file`, validated. A line that is a Z85 key is a key even when it starts
// with '#' ('#' is a Z85 digit); other lines starting with '#' are comments.
std::vector<std::string> key_lines(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw IoError(fmt::format("{}: cannot read the key file", file.string()));
  std::vector<std::string> keys;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    line = trim(line);
    if (is_z85_key(line)) {
      keys.push_back(line);
      continue;
    }
    if (line.empty() || line[0] == '#') continue;
    throw FormatError(fmt::format("{}:{}: not a 40-character Z85 CURVE key", file.string(), n));
  }
  return keys;
}

}  // namespace

bool is_z85_key(std::string_view key) {
  if (key.size() != 40) return false;
  static constexpr std::string_view kZ85 =
      "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";
  return std::all_of(key.begin(), key.end(), [](char c) { return kZ85.find(c) != std::string_view::npos; });
}

CurveKeyPair generate_curve_keypair() {
  char pub[41], sec[41];
  if (zmq_curve_keypair(pub, sec) != 0)
    throw IoError(fmt::format("cannot generate a CURVE key pair: {} (is libzmq built with libsodium?)",
                              zmq_strerror(zmq_errno())));
  return {pub, sec};
}

std::string curve_public_key(const std::string& secret_z85) {
  if (!is_z85_key(secret_z85)) throw InvalidArgument("not a 40-character Z85 CURVE secret key");
  char pub[41];
  if (zmq_curve_public(pub, secret_z85.c_str()) != 0)
    throw InvalidArgument(fmt::format("cannot derive a CURVE public key: {}", zmq_strerror(zmq_errno())));
  return pub;
}

void write_curve_keypair(const fs::path& dir, const std::string& name, const CurveKeyPair& pair,
                         bool overwrite) {
  if (name.empty() || name.find('/') != std::string::npos)
    throw InvalidArgument(fmt::format("key name '{}': expected a plain file name", name));
  fs::create_directories(dir);
  const fs::path pub = dir / (name + ".key"), sec = dir / (name + ".key_secret");
  for (const fs::path& p : {pub, sec})
    if (!overwrite && fs::exists(p))
      throw InvalidArgument(
          fmt::format("{} exists: refusing to replace a key (remove it first)", p.string()));
  io::write_file_atomically(
      sec, fmt::format("# FluxVLA CURVE secret key '{}': keep private\n{}\n", name, pair.secret_key));
  ::chmod(sec.c_str(), 0600);
  io::write_file_atomically(pub, fmt::format("# FluxVLA CURVE public key '{}'\n{}\n", name, pair.public_key));
}

std::string read_curve_key(const fs::path& file) {
  const std::vector<std::string> keys = key_lines(file);
  if (keys.size() != 1)
    throw FormatError(fmt::format("{}: expected one CURVE key, found {}", file.string(), keys.size()));
  return keys[0];
}

std::vector<std::string> read_curve_allow_list(const fs::path& file_or_dir) {
  if (!fs::is_directory(file_or_dir)) {
    std::vector<std::string> keys = key_lines(file_or_dir);
    if (keys.empty())
      throw FormatError(fmt::format("{}: no CURVE keys in the allow-list", file_or_dir.string()));
    return keys;
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(file_or_dir))
    if (e.is_regular_file() && e.path().extension() == ".key") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<std::string> keys;
  for (const fs::path& f : files)
    for (std::string& k : key_lines(f)) keys.push_back(std::move(k));
  if (keys.empty())
    throw FormatError(fmt::format("{}: no *.key files with CURVE keys", file_or_dir.string()));
  return keys;
}

void apply_curve_client(void* socket, const std::string& server_public, const std::string& client_public,
                        const std::string& client_secret) {
  set_key(socket, ZMQ_CURVE_SERVERKEY, server_public, "server public key");
  set_key(socket, ZMQ_CURVE_PUBLICKEY, client_public, "client public key");
  set_key(socket, ZMQ_CURVE_SECRETKEY, client_secret, "client secret key");
}

void apply_curve_server(void* socket, const std::string& server_secret) {
  const int on = 1;
  if (zmq_setsockopt(socket, ZMQ_CURVE_SERVER, &on, sizeof on) != 0)
    throw InvalidArgument(fmt::format("cannot enable CURVE: {}", zmq_strerror(zmq_errno())));
  set_key(socket, ZMQ_CURVE_SECRETKEY, server_secret, "server secret key");
}

bool is_loopback_endpoint(std::string_view endpoint) {
  if (endpoint.starts_with("ipc://") || endpoint.starts_with("inproc://")) return true;
  if (!endpoint.starts_with("tcp://")) return false;
  std::string_view host = endpoint.substr(6);
  if (host.starts_with("[")) {
    const auto close = host.find(']');
    return close != std::string_view::npos && host.substr(1, close - 1) == "::1";
  }
  host = host.substr(0, host.rfind(':'));
  return host == "localhost" || host.starts_with("127.");
}

}  // namespace fluxvla::serve
