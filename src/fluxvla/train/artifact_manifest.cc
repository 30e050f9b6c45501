#include "fluxvla/train/artifact_manifest.h"

#include <sodium.h>

#include <chrono>
#include <fstream>
#include <set>
#include <sstream>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/version.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::train {

namespace fs = std::filesystem;

namespace {

constexpr const char* kManifest = "manifest.json";

std::map<std::string, fs::path> files_under(const fs::path& dir) {
  std::map<std::string, fs::path> out;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    const std::string rel = fs::relative(entry.path(), dir).generic_string();
    if (rel == kManifest) continue;
    out.emplace(rel, entry.path());
  }
  return out;
}

}  // namespace

std::string sha256_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open to hash", path.string()));
  crypto_hash_sha256_state state;
  crypto_hash_sha256_init(&state);
  std::vector<char> buffer(1 << 20);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const std::streamsize got = in.gcount();
    if (got > 0)
      crypto_hash_sha256_update(&state, reinterpret_cast<const unsigned char*>(buffer.data()),
                                static_cast<unsigned long long>(got));
  }
  if (in.bad()) throw IoError(fmt::format("{}: read failed while hashing", path.string()));
  unsigned char digest[crypto_hash_sha256_BYTES];
  crypto_hash_sha256_final(&state, digest);
  std::string hex;
  for (unsigned char b : digest) hex += fmt::format("{:02x}", b);
  return hex;
}

void write_manifest(const fs::path& dir, ArtifactManifest manifest) {
  if (manifest.engine_version.empty()) manifest.engine_version = engine_version();
  if (manifest.created_unix == 0) {
    manifest.created_unix =
        std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch())
            .count();
  }
  manifest.files.clear();
  for (const auto& [rel, path] : files_under(dir)) {
    manifest.files[rel] = {sha256_file(path), static_cast<int64_t>(fs::file_size(path))};
  }
  nlohmann::ordered_json j = {{"format", manifest.format},
                              {"engine_version", manifest.engine_version},
                              {"model_type", manifest.model_type},
                              {"created_unix", manifest.created_unix},
                              {"info", manifest.info}};
  nlohmann::ordered_json files = nlohmann::ordered_json::object();
  for (const auto& [rel, f] : manifest.files) files[rel] = {{"sha256", f.sha256}, {"bytes", f.bytes}};
  j["files"] = std::move(files);
  io::AtomicFileWriter out(dir / kManifest);
  out.write(j.dump(2) + "\n");
  out.commit();
}

ArtifactManifest read_manifest(const fs::path& dir) {
  const fs::path path = dir / kManifest;
  std::ifstream in(path);
  if (!in)
    throw FormatError(fmt::format(
        "{}: missing — not a fluxvla artifact (export one with `fluxvla artifact export`)", path.string()));
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::ordered_json j;
  try {
    j = nlohmann::ordered_json::parse(text.str());
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: not valid JSON: {}", path.string(), e.what()));
  }
  ArtifactManifest m;
  try {
    m.format = j.at("format").get<std::string>();
    if (m.format != "fluxvla.artifact/1") {
      throw FormatError(fmt::format("{}: format '{}' is not supported (expected fluxvla.artifact/1)",
                                    path.string(), m.format));
    }
    m.engine_version = j.at("engine_version").get<std::string>();
    m.model_type = j.at("model_type").get<std::string>();
    m.created_unix = j.at("created_unix").get<int64_t>();
    m.info = j.value("info", nlohmann::ordered_json::object());
    for (const auto& [rel, f] : j.at("files").items()) {
      m.files[rel] = {f.at("sha256").get<std::string>(), f.at("bytes").get<int64_t>()};
    }
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: {}", path.string(), e.what()));
  }
  return m;
}

ArtifactManifest verify_artifact(const fs::path& dir) {
  ArtifactManifest m = read_manifest(dir);
  const auto present = files_under(dir);
  for (const auto& [rel, f] : m.files) {
    const fs::path path = dir / rel;
    if (!fs::is_regular_file(path)) {
      throw FormatError(
          fmt::format("{}: artifact file '{}' listed in manifest.json is missing", dir.string(), rel));
    }
    const auto bytes = static_cast<int64_t>(fs::file_size(path));
    if (bytes != f.bytes) {
      throw FormatError(fmt::format("{}: '{}' has {} bytes, manifest.json says {} (modified or truncated)",
                                    dir.string(), rel, bytes, f.bytes));
    }
    const std::string hash = sha256_file(path);
    if (hash != f.sha256) {
      throw FormatError(fmt::format("{}: '{}' SHA-256 {} differs from manifest.json's {} (modified)",
                                    dir.string(), rel, hash, f.sha256));
    }
  }
  for (const auto& [rel, _] : present) {
    if (m.files.count(rel) == 0) {
      throw FormatError(
          fmt::format("{}: '{}' is not listed in manifest.json (added after export)", dir.string(), rel));
    }
  }
  return m;
}

}  // namespace fluxvla::train
