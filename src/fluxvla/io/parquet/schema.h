// Parquet schema tree: the flat SchemaElement list of the footer rebuilt as a tree, with each
// leaf column's definition/repetition levels and the level thresholds that assembly needs.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fluxvla/core/dtype.h"
#include "fluxvla/io/parquet/metadata.h"

namespace fluxvla::io::parquet {

struct SchemaNode {
  SchemaElement element;
  int parent = -1;  // -1 for the root
  std::vector<int> children;
  int16_t def_level = 0;  // number of non-required nodes from the top-level field to here
  int16_t rep_level = 0;  // number of repeated nodes from the top-level field to here
  int leaf_index = -1;    // position among leaves, or -1 for groups
};

// How a leaf's values come out of the reader.
enum class LeafKind { kFixed, kBoolean, kByteArray };

struct LeafColumn {
  int node = 0;
  std::vector<std::string> path;  // from the top-level field to the leaf
  std::string name;               // path joined with "."
  PhysicalType physical_type = PhysicalType::kInt32;
  int32_t type_length = 0;
  int16_t max_def = 0;
  int16_t max_rep = 0;
  // Per repetition level r (index r-1): def level of the repeated node (a list at level r has
  // at least one element when def >= this) and def level of its parent (the list is non-null
  // when def >= this).
  std::vector<int16_t> repeated_def;
  std::vector<int16_t> list_present_def;
  LeafKind kind = LeafKind::kFixed;
  size_t physical_width = 0;    // bytes per value as stored (fixed kinds)
  DType dtype = DType::kUInt8;  // output dtype (kUInt8 bytes for byte arrays)
  bool is_string = false;       // UTF8 / STRING annotated
};

class Schema {
 public:
  // Builds the tree; throws FormatError("<context>: ...") for malformed schemas.
  static Schema build(const std::vector<SchemaElement>& elements, const std::string& context);

  const std::vector<SchemaNode>& nodes() const { return nodes_; }
  const std::vector<LeafColumn>& leaves() const { return leaves_; }
  // Top-level field node ids (children of the root), in order.
  const std::vector<int>& fields() const { return nodes_[0].children; }

  // Human-readable type of a node: "float32", "list<float32>", "struct<bytes: binary, path: string>".
  std::string describe(int node) const;

 private:
  std::vector<SchemaNode> nodes_;
  std::vector<LeafColumn> leaves_;
};

}  // namespace fluxvla::io::parquet
