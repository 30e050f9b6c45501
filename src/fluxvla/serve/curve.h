// CURVE keys for policy serving (docs/serving.md "Security"): generation, key files, the
// client allow-list, applying keys to a socket, and the loopback test that decides whether a
// bind needs them. Keys are Z85 text (40 characters), as ZeroMQ prints them.
//
// Key files: NAME.key holds the public key, NAME.key_secret the secret key (mode 0600); each is
// one Z85 line after optional comment lines (a line starting with `#` that is not itself a key:
// `#` is a Z85 digit). An allow-list is a key file, a file of one key
// per line, or a folder whose *.key files are read.
// Errors: FormatError naming the file and line for a malformed key, IoError for unreadable
// files. Thread-safety: plain functions.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::serve {

struct CurveKeyPair {
  std::string public_key;  // Z85
  std::string secret_key;  // Z85
};

CurveKeyPair generate_curve_keypair();
// The public key of a secret key (InvalidArgument unless `secret_z85` is a Z85 key).
std::string curve_public_key(const std::string& secret_z85);
bool is_z85_key(std::string_view key);

// Writes dir/NAME.key and dir/NAME.key_secret atomically; refuses (InvalidArgument naming the
// file) to replace existing files unless `overwrite`.
void write_curve_keypair(const std::filesystem::path& dir, const std::string& name, const CurveKeyPair& pair,
                         bool overwrite = false);
std::string read_curve_key(const std::filesystem::path& file);
std::vector<std::string> read_curve_allow_list(const std::filesystem::path& file_or_dir);

// Client side of CURVE on a raw ZeroMQ socket handle (void* from zmq::socket_t::handle()).
void apply_curve_client(void* socket, const std::string& server_public, const std::string& client_public,
                        const std::string& client_secret);

// Server side: CURVE on, with the server's secret key (its public key is derived by ZeroMQ).
void apply_curve_server(void* socket, const std::string& server_secret);

// tcp://127.x.x.x:*, tcp://localhost:*, tcp://[::1]:*, ipc:// and inproc:// endpoints.
bool is_loopback_endpoint(std::string_view endpoint);

}  // namespace fluxvla::serve
