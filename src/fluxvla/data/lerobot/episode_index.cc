#include "fluxvla/data/lerobot/episode_index.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/io/parquet/reader.h"

namespace fluxvla::data::lerobot {
namespace {

namespace fs = std::filesystem;
using io::parquet::ColumnData;
using io::parquet::ParquetReader;
using nlohmann::json;

std::vector<json> read_jsonl(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError(fmt::format("{}: cannot open", path.string()));
  std::vector<json> lines;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    try {
      lines.push_back(json::parse(line));
    } catch (const json::parse_error& e) {
      throw FormatError(fmt::format("{}:{}: invalid JSON: {}", path.string(), number, e.what()));
    }
  }
  return lines;
}

int64_t int_field(const json& obj, const char* key, const std::string& where) {
  if (!obj.is_object() || !obj.contains(key) || !obj.at(key).is_number_integer()) {
    throw FormatError(fmt::format("{}: '{}' is missing or not an integer", where, key));
  }
  return obj.at(key).get<int64_t>();
}

int64_t int_at(const ColumnData& c, int64_t row) {
  if (c.is_byte_array || row >= c.num_slots)
    throw FormatError(fmt::format("column '{}' is not an integer column", c.name));
  return static_cast<int64_t>(c.values.value_as_double(row));
}

double double_at(const ColumnData& c, int64_t row) { return c.values.value_as_double(row); }

std::vector<fs::path> sorted_files(const fs::path& dir, const std::string& extension) {
  std::vector<fs::path> out;
  if (!fs::is_directory(dir)) return out;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file() && entry.path().extension() == extension) out.push_back(entry.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void check_totals(const DatasetInfo& info, std::vector<Episode>& episodes, size_t num_tasks,
                  const fs::path& root) {
  const std::string info_file = (root / "meta" / "info.json").string();
  // info.json is the writer's commit point: entries beyond its totals belong to a save that was
  // interrupted before it committed, and are ignored.
  if (static_cast<int64_t>(episodes.size()) > info.total_episodes && info.total_episodes >= 0) {
    log_warn("{}: ignoring {} episode entries beyond total_episodes = {} (an interrupted write?)", info_file,
             static_cast<int64_t>(episodes.size()) - info.total_episodes, info.total_episodes);
    episodes.resize(static_cast<size_t>(info.total_episodes));
  }
  if (static_cast<int64_t>(episodes.size()) != info.total_episodes) {
    throw FormatError(fmt::format("{}: total_episodes is {}, the episode metadata lists {}", info_file,
                                  info.total_episodes, episodes.size()));
  }
  const int64_t frames = episodes.empty() ? 0 : episodes.back().to_index;
  if (frames != info.total_frames) {
    throw FormatError(
        fmt::format("{}: total_frames is {}, the episodes hold {}", info_file, info.total_frames, frames));
  }
  if (static_cast<int64_t>(num_tasks) < info.total_tasks) {
    throw FormatError(
        fmt::format("{}: total_tasks is {}, the tasks table has {}", info_file, info.total_tasks, num_tasks));
  }
}

void load_v21(const fs::path& root, const DatasetInfo& info, std::vector<Episode>* episodes,
              std::vector<std::string>* tasks) {
  const fs::path tasks_file = root / "meta" / "tasks.jsonl";
  const auto task_lines = read_jsonl(tasks_file);
  tasks->assign(task_lines.size(), "");
  std::vector<bool> seen_task(task_lines.size(), false);
  for (size_t i = 0; i < task_lines.size(); ++i) {
    const std::string where = fmt::format("{}:{}", tasks_file.string(), i + 1);
    const int64_t t = int_field(task_lines[i], "task_index", where);
    if (t < 0 || t >= static_cast<int64_t>(task_lines.size()) || seen_task[t]) {
      throw FormatError(fmt::format("{}: task_index {} is out of range or repeated", where, t));
    }
    if (!task_lines[i].contains("task") || !task_lines[i].at("task").is_string()) {
      throw FormatError(fmt::format("{}: 'task' is missing or not a string", where));
    }
    seen_task[t] = true;
    (*tasks)[t] = task_lines[i].at("task").get<std::string>();
  }
  const fs::path episodes_file = root / "meta" / "episodes.jsonl";
  const auto lines = read_jsonl(episodes_file);
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string where = fmt::format("{}:{}", episodes_file.string(), i + 1);
    Episode e;
    e.episode_index = int_field(lines[i], "episode_index", where);
    e.length = int_field(lines[i], "length", where);
    if (e.length <= 0)
      throw FormatError(fmt::format("{}: episode {} has length {}", where, e.episode_index, e.length));
    if (lines[i].contains("tasks") && lines[i].at("tasks").is_array()) {
      for (const auto& t : lines[i].at("tasks")) {
        if (t.is_string()) e.tasks.push_back(t.get<std::string>());
      }
    }
    episodes->push_back(std::move(e));
  }
  std::sort(episodes->begin(), episodes->end(),
            [](const Episode& a, const Episode& b) { return a.episode_index < b.episode_index; });
  int64_t next = 0;
  for (size_t i = 0; i < episodes->size(); ++i) {
    Episode& e = (*episodes)[i];
    if (i > 0 && e.episode_index == (*episodes)[i - 1].episode_index) {
      throw FormatError(
          fmt::format("{}: episode {} is listed twice", episodes_file.string(), e.episode_index));
    }
    e.from_index = next;
    e.to_index = next + e.length;
    next = e.to_index;
    const int64_t chunk = e.episode_index / info.chunks_size;
    e.data_file =
        expand_template(info.data_path, {}, {{"episode_chunk", chunk}, {"episode_index", e.episode_index}},
                        "meta/info.json: data_path");
    for (const auto& key : info.video_keys()) {
      CameraSegment seg;
      seg.file = expand_template(*info.video_path, {{"video_key", key}},
                                 {{"episode_chunk", chunk}, {"episode_index", e.episode_index}},
                                 "meta/info.json: video_path");
      seg.to_timestamp_s = static_cast<double>(e.length) / info.fps;
      e.videos[key] = seg;
    }
  }
}

void load_v30(const fs::path& root, const DatasetInfo& info, std::vector<Episode>* episodes,
              std::vector<std::string>* tasks) {
  const fs::path tasks_file = root / "meta" / "tasks.parquet";
  {
    const auto reader =
        with_context(tasks_file.string(), [&] { return ParquetReader::open(tasks_file.string()); });
    const ColumnData index = reader->read_column("task_index");
    const std::vector<std::string> names = reader->column_names();
    const std::string name_column =
        std::find(names.begin(), names.end(), "task") != names.end() ? "task" : "__index_level_0__";
    const ColumnData text = reader->read_column(name_column);
    tasks->assign(index.num_rows, "");
    for (int64_t r = 0; r < index.num_rows; ++r) {
      const int64_t t = int_at(index, r);
      if (t < 0 || t >= index.num_rows) {
        throw FormatError(fmt::format("{}: row {}: task_index {} out of range", tasks_file.string(), r, t));
      }
      (*tasks)[t] = std::string(text.bytes_at(r));
    }
  }
  const auto files = sorted_files(root / "meta" / "episodes", ".parquet");
  if (files.empty() && info.total_episodes == 0) return;
  if (files.empty())
    throw FormatError(fmt::format("{}: no episode metadata files", (root / "meta" / "episodes").string()));
  for (const auto& file : files) {
    with_context(file.string(), [&] {
      const auto reader = ParquetReader::open(file.string());
      const ColumnData ep = reader->read_column("episode_index");
      const ColumnData length = reader->read_column("length");
      const ColumnData from = reader->read_column("dataset_from_index");
      const ColumnData to = reader->read_column("dataset_to_index");
      const ColumnData chunk = reader->read_column("data/chunk_index");
      const ColumnData file_index = reader->read_column("data/file_index");
      const ColumnData task_lists = reader->read_column("tasks");
      std::map<std::string, std::array<ColumnData, 4>> cams;
      for (const auto& key : info.video_keys()) {
        const std::string p = "videos/" + key + "/";
        cams[key] = {reader->read_column(p + "chunk_index"), reader->read_column(p + "file_index"),
                     reader->read_column(p + "from_timestamp"), reader->read_column(p + "to_timestamp")};
      }
      for (int64_t r = 0; r < ep.num_rows; ++r) {
        Episode e;
        e.episode_index = int_at(ep, r);
        e.length = int_at(length, r);
        e.from_index = int_at(from, r);
        e.to_index = int_at(to, r);
        if (e.to_index - e.from_index != e.length || e.length <= 0) {
          throw FormatError(fmt::format("episode {}: index range [{}, {}) does not match length {}",
                                        e.episode_index, e.from_index, e.to_index, e.length));
        }
        if (!task_lists.list_offsets.empty()) {
          const auto offs = task_lists.list_offsets[0].span<int64_t>();
          for (int64_t k = offs[r]; k < offs[r + 1]; ++k) e.tasks.emplace_back(task_lists.bytes_at(k));
        }
        e.data_file = expand_template(
            info.data_path, {}, {{"chunk_index", int_at(chunk, r)}, {"file_index", int_at(file_index, r)}},
            "meta/info.json: data_path");
        for (const auto& [key, c] : cams) {
          CameraSegment seg;
          seg.file = expand_template(*info.video_path, {{"video_key", key}},
                                     {{"chunk_index", int_at(c[0], r)}, {"file_index", int_at(c[1], r)}},
                                     "meta/info.json: video_path");
          seg.from_timestamp_s = double_at(c[2], r);
          seg.to_timestamp_s = double_at(c[3], r);
          e.videos[key] = seg;
        }
        episodes->push_back(std::move(e));
      }
    });
  }
  std::sort(episodes->begin(), episodes->end(),
            [](const Episode& a, const Episode& b) { return a.episode_index < b.episode_index; });
  std::map<fs::path, int64_t> first_index;
  for (size_t i = 0; i < episodes->size(); ++i) {
    const Episode& e = (*episodes)[i];
    if (i > 0 && e.episode_index == (*episodes)[i - 1].episode_index) {
      throw FormatError(fmt::format("{}: episode {} is listed twice", (root / "meta" / "episodes").string(),
                                    e.episode_index));
    }
    const int64_t expected = i == 0 ? 0 : (*episodes)[i - 1].to_index;
    if (e.from_index != expected) {
      throw FormatError(
          fmt::format("{}: episode {} starts at global index {}, expected {} (ranges must be contiguous)",
                      (root / "meta" / "episodes").string(), e.episode_index, e.from_index, expected));
    }
    auto [it, inserted] = first_index.emplace(e.data_file, e.from_index);
    if (!inserted) it->second = std::min(it->second, e.from_index);
  }
  for (Episode& e : *episodes) e.data_row_offset = e.from_index - first_index[e.data_file];
}

}  // namespace

EpisodeIndex EpisodeIndex::load(const fs::path& root, const DatasetInfo& info) {
  EpisodeIndex index;
  if (info.version == FormatVersion::kV21) {
    load_v21(root, info, &index.episodes_, &index.tasks_);
  } else {
    load_v30(root, info, &index.episodes_, &index.tasks_);
  }
  check_totals(info, index.episodes_, index.tasks_.size(), root);
  return index;
}

const Episode& EpisodeIndex::episode(int64_t episode_index) const {
  auto it = std::lower_bound(episodes_.begin(), episodes_.end(), episode_index,
                             [](const Episode& e, int64_t i) { return e.episode_index < i; });
  if (it == episodes_.end() || it->episode_index != episode_index) {
    throw InvalidArgument(fmt::format(
        "no episode {} (the dataset has {} episodes{})", episode_index, episodes_.size(),
        episodes_.empty()
            ? ""
            : fmt::format(", {}..{}", episodes_.front().episode_index, episodes_.back().episode_index)));
  }
  return *it;
}

const Episode& EpisodeIndex::episode_of_frame(int64_t index, int64_t* frame_in_episode) const {
  if (index < 0 || index >= num_frames()) {
    throw InvalidArgument(fmt::format("frame index {} out of range [0, {})", index, num_frames()));
  }
  auto it = std::upper_bound(episodes_.begin(), episodes_.end(), index,
                             [](int64_t i, const Episode& e) { return i < e.to_index; });
  *frame_in_episode = index - it->from_index;
  return *it;
}

}  // namespace fluxvla::data::lerobot
