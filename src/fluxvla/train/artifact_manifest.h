// The policy artifact's manifest.json (DESIGN.md section 7): what the artifact is and a hash of
// every file in it, so evaluation, serving and deployment can trust a folder they did not write.
//
//   {"format": "fluxvla.artifact/1", "engine_version": "...", "model_type": "Pi0Policy",
//    "created_unix": 1765500000, "info": {...free-form: state/action layout, normalization...},
//    "files": {"model.safetensors": {"sha256": "...", "bytes": 123}, "stats.json": {...}, ...}}
//
// write_manifest() hashes every regular file under the folder (recursively, sorted, the manifest
// itself excluded) and writes manifest.json atomically. verify_artifact() reads it back and
// checks that every listed file exists with its size and SHA-256, and that no unlisted file
// was added; errors (FormatError) name the file and what differs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

namespace fluxvla::train {

struct ArtifactFile {
  std::string sha256;  // lower-case hex
  int64_t bytes = 0;
};

struct ArtifactManifest {
  std::string format = "fluxvla.artifact/1";
  std::string engine_version;
  std::string model_type;
  int64_t created_unix = 0;
  nlohmann::ordered_json info = nlohmann::ordered_json::object();
  std::map<std::string, ArtifactFile> files;  // relative path -> hash
};

// SHA-256 of a file as lower-case hex; throws IoError naming it.
std::string sha256_file(const std::filesystem::path& path);

// Fills manifest.files from `dir` and writes dir/manifest.json.
void write_manifest(const std::filesystem::path& dir, ArtifactManifest manifest);
ArtifactManifest read_manifest(const std::filesystem::path& dir);
// read_manifest + the checks above.
ArtifactManifest verify_artifact(const std::filesystem::path& dir);

}  // namespace fluxvla::train
