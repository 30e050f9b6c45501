#include "fluxvla/io/parquet/schema.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::io::parquet {
namespace {

constexpr int kMaxSchemaDepth = 32;

void resolve_leaf_type(LeafColumn* leaf, const SchemaElement& e, const std::string& context) {
  using K = LogicalType::Kind;
  const auto converted = e.converted_type;
  const auto& logical = e.logical_type;
  switch (*e.type) {
    case PhysicalType::kBoolean:
      leaf->kind = LeafKind::kBoolean;
      leaf->dtype = DType::kBool;
      leaf->physical_width = 1;
      return;
    case PhysicalType::kInt32: {
      leaf->physical_width = 4;
      leaf->dtype = DType::kInt32;
      int bits = 32;
      bool is_signed = true;
      if (logical.kind == K::kInteger) {
        bits = logical.int_bit_width;
        is_signed = logical.int_signed;
      } else if (converted) {
        switch (*converted) {
          case ConvertedType::kInt8: bits = 8; break;
          case ConvertedType::kInt16: bits = 16; break;
          case ConvertedType::kUint8: bits = 8, is_signed = false; break;
          case ConvertedType::kUint16: bits = 16, is_signed = false; break;
          case ConvertedType::kUint32: bits = 32, is_signed = false; break;
          default: break;
        }
      }
      if (bits == 8) leaf->dtype = is_signed ? DType::kInt8 : DType::kUInt8;
      if (bits == 16 && is_signed) leaf->dtype = DType::kInt16;
      if (bits == 16 && !is_signed) leaf->dtype = DType::kInt32;  // no uint16 dtype: widen
      if (bits == 32 && !is_signed) leaf->dtype = DType::kInt64;  // widen uint32
      return;
    }
    case PhysicalType::kInt64:
      leaf->physical_width = 8;
      leaf->dtype = DType::kInt64;  // uint64 is read as its int64 bit pattern
      return;
    case PhysicalType::kFloat:
      leaf->physical_width = 4;
      leaf->dtype = DType::kFloat32;
      return;
    case PhysicalType::kDouble:
      leaf->physical_width = 8;
      leaf->dtype = DType::kFloat64;
      return;
    case PhysicalType::kInt96:
      leaf->kind = LeafKind::kByteArray;  // legacy timestamps: exposed as 12-byte values
      leaf->physical_width = 12;
      return;
    case PhysicalType::kFixedLenByteArray:
      if (e.type_length <= 0) {
        throw FormatError(fmt::format("{}: column '{}' FIXED_LEN_BYTE_ARRAY with type_length {}", context,
                                      leaf->name, e.type_length));
      }
      leaf->physical_width = static_cast<size_t>(e.type_length);
      if (logical.kind == K::kFloat16 && e.type_length == 2) {
        leaf->dtype = DType::kFloat16;
        return;
      }
      leaf->kind = LeafKind::kByteArray;
      return;
    case PhysicalType::kByteArray:
      leaf->kind = LeafKind::kByteArray;
      leaf->is_string =
          logical.kind == K::kString || logical.kind == K::kJson || logical.kind == K::kEnum ||
          (converted && (*converted == ConvertedType::kUtf8 || *converted == ConvertedType::kJson ||
                         *converted == ConvertedType::kEnum));
      return;
  }
}

}  // namespace

Schema Schema::build(const std::vector<SchemaElement>& elements, const std::string& context) {
  Schema s;
  if (elements.empty()) throw FormatError(context + ": empty schema");
  s.nodes_.reserve(elements.size());
  size_t next = 0;
  // Iterative DFS over the flat list: each group consumes num_children following subtrees.
  struct Frame {
    int node;
    int remaining;
  };
  std::vector<Frame> stack;
  auto add = [&](int parent) {
    const SchemaElement& e = elements[next];
    SchemaNode node;
    node.element = e;
    node.parent = parent;
    if (parent >= 0) {
      const SchemaNode& p = s.nodes_[parent];
      const Repetition rep = e.repetition.value_or(Repetition::kRequired);
      node.def_level = static_cast<int16_t>(p.def_level + (rep != Repetition::kRequired ? 1 : 0));
      node.rep_level = static_cast<int16_t>(p.rep_level + (rep == Repetition::kRepeated ? 1 : 0));
    }
    const int id = static_cast<int>(s.nodes_.size());
    s.nodes_.push_back(std::move(node));
    if (parent >= 0) s.nodes_[parent].children.push_back(id);
    ++next;
    return id;
  };
  const int root = add(-1);
  if (elements[0].type) throw FormatError(context + ": schema root is not a group");
  if (elements[0].num_children < 0) throw FormatError(context + ": negative num_children at the schema root");
  stack.push_back({root, elements[0].num_children});
  while (!stack.empty()) {
    if (stack.back().remaining == 0) {
      stack.pop_back();
      continue;
    }
    --stack.back().remaining;
    if (next >= elements.size()) {
      throw FormatError(
          fmt::format("{}: schema declares more children than its {} elements", context, elements.size()));
    }
    const int id = add(stack.back().node);
    const SchemaElement& e = s.nodes_[id].element;
    if (!e.type) {
      if (e.num_children <= 0) {
        throw FormatError(
            fmt::format("{}: schema group '{}' has {} children", context, e.name, e.num_children));
      }
      if (stack.size() >= kMaxSchemaDepth) throw FormatError(context + ": schema nested too deeply");
      stack.push_back({id, e.num_children});
    }
  }
  if (next != elements.size()) {
    throw FormatError(
        fmt::format("{}: schema has {} elements but the tree uses {}", context, elements.size(), next));
  }
  // Leaves in depth-first order = column order.
  for (int id = 0; id < static_cast<int>(s.nodes_.size()); ++id) {
    SchemaNode& node = s.nodes_[id];
    if (!node.element.type) continue;
    LeafColumn leaf;
    leaf.node = id;
    std::vector<int> chain;
    for (int n = id; n > 0; n = s.nodes_[n].parent) chain.insert(chain.begin(), n);
    for (int n : chain) leaf.path.push_back(s.nodes_[n].element.name);
    for (size_t i = 0; i < leaf.path.size(); ++i) leaf.name += (i ? "." : "") + leaf.path[i];
    leaf.physical_type = *node.element.type;
    leaf.type_length = node.element.type_length;
    leaf.max_def = node.def_level;
    leaf.max_rep = node.rep_level;
    for (int n : chain) {
      const SchemaNode& c = s.nodes_[n];
      if (c.element.repetition == Repetition::kRepeated) {
        leaf.repeated_def.push_back(c.def_level);
        leaf.list_present_def.push_back(c.parent > 0 ? s.nodes_[c.parent].def_level : 0);
      }
    }
    resolve_leaf_type(&leaf, node.element, context);
    node.leaf_index = static_cast<int>(s.leaves_.size());
    s.leaves_.push_back(std::move(leaf));
  }
  return s;
}

std::string Schema::describe(int id) const {
  const SchemaNode& node = nodes_[id];
  const SchemaElement& e = node.element;
  if (e.type) {
    const LeafColumn& leaf = leaves_[node.leaf_index];
    std::string t;
    if (leaf.kind == LeafKind::kByteArray) {
      t = leaf.is_string
              ? "string"
              : (e.type == PhysicalType::kFixedLenByteArray ? fmt::format("fixed_binary[{}]", e.type_length)
                                                            : "binary");
    } else {
      t = std::string(dtype_name(leaf.dtype));
    }
    if (e.repetition == Repetition::kRepeated) return "repeated " + t;
    return t;
  }
  const bool is_list =
      e.logical_type.kind == LogicalType::Kind::kList || e.converted_type == ConvertedType::kList;
  const bool is_map = e.logical_type.kind == LogicalType::Kind::kMap ||
                      e.converted_type == ConvertedType::kMap ||
                      e.converted_type == ConvertedType::kMapKeyValue;
  if (is_list && node.children.size() == 1) {
    const SchemaNode& repeated = nodes_[node.children[0]];
    if (!repeated.element.type && repeated.children.size() == 1)
      return "list<" + describe(repeated.children[0]) + ">";
    if (repeated.element.type) return "list<" + std::string(describe(node.children[0])).substr(9) + ">";
  }
  if (is_map && node.children.size() == 1 && nodes_[node.children[0]].children.size() == 2) {
    const SchemaNode& kv = nodes_[node.children[0]];
    return "map<" + describe(kv.children[0]) + ", " + describe(kv.children[1]) + ">";
  }
  std::string out = e.repetition == Repetition::kRepeated ? "repeated struct<" : "struct<";
  for (size_t i = 0; i < node.children.size(); ++i) {
    out += (i ? ", " : "") + nodes_[node.children[i]].element.name + ": " + describe(node.children[i]);
  }
  return out + ">";
}

}  // namespace fluxvla::io::parquet
