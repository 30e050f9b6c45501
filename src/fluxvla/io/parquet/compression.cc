#include "fluxvla/io/parquet/compression.h"

#include <fmt/format.h>
#include <snappy.h>
#include <zlib.h>
#include <zstd.h>

#include <cstring>

#include "fluxvla/core/error.h"

namespace fluxvla::io::parquet {

bool codec_supported(Codec codec) {
  return codec == Codec::kUncompressed || codec == Codec::kSnappy || codec == Codec::kZstd ||
         codec == Codec::kGzip;
}

void decompress(Codec codec, const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size,
                const std::string& context) {
  const auto fail = [&](const std::string& what) -> void {
    throw FormatError(fmt::format("{}: {} decompression failed: {}", context, to_string(codec), what));
  };
  switch (codec) {
    case Codec::kUncompressed:
      if (in_size != out_size) fail(fmt::format("stored size {} != expected {}", in_size, out_size));
      if (out_size) std::memcpy(out, in, out_size);
      return;
    case Codec::kSnappy: {
      size_t length = 0;
      const char* src = reinterpret_cast<const char*>(in);
      if (!snappy::GetUncompressedLength(src, in_size, &length)) fail("corrupt header");
      if (length != out_size) fail(fmt::format("decompressed size {} != expected {}", length, out_size));
      if (!snappy::RawUncompress(src, in_size, reinterpret_cast<char*>(out))) fail("corrupt data");
      return;
    }
    case Codec::kZstd: {
      const size_t n = ZSTD_decompress(out, out_size, in, in_size);
      if (ZSTD_isError(n)) fail(ZSTD_getErrorName(n));
      if (n != out_size) fail(fmt::format("decompressed size {} != expected {}", n, out_size));
      return;
    }
    case Codec::kGzip: {
      z_stream stream{};
      // 15 + 32: accept gzip or zlib headers, as writers differ.
      if (inflateInit2(&stream, 15 + 32) != Z_OK) fail("inflateInit2");
      stream.next_in = const_cast<Bytef*>(in);
      stream.avail_in = static_cast<uInt>(in_size);
      stream.next_out = out;
      stream.avail_out = static_cast<uInt>(out_size);
      const int rc = inflate(&stream, Z_FINISH);
      const size_t produced = out_size - stream.avail_out;
      inflateEnd(&stream);
      if (rc != Z_STREAM_END)
        fail(rc == Z_BUF_ERROR ? "output larger than expected or input truncated" : "corrupt data");
      if (produced != out_size) fail(fmt::format("decompressed size {} != expected {}", produced, out_size));
      return;
    }
    default:
      throw FormatError(fmt::format(
          "{}: compression codec {} is not supported (supported: UNCOMPRESSED, SNAPPY, ZSTD, GZIP)", context,
          to_string(codec)));
  }
}

void compress(Codec codec, const uint8_t* in, size_t in_size, std::string* out) {
  switch (codec) {
    case Codec::kUncompressed: out->append(reinterpret_cast<const char*>(in), in_size); return;
    case Codec::kSnappy: {
      std::string compressed;
      snappy::Compress(reinterpret_cast<const char*>(in), in_size, &compressed);
      out->append(compressed);
      return;
    }
    case Codec::kZstd: {
      const size_t bound = ZSTD_compressBound(in_size);
      const size_t start = out->size();
      out->resize(start + bound);
      const size_t n = ZSTD_compress(out->data() + start, bound, in, in_size, 3);
      if (ZSTD_isError(n)) throw Error(fmt::format("zstd compression failed: {}", ZSTD_getErrorName(n)));
      out->resize(start + n);
      return;
    }
    case Codec::kGzip: {
      z_stream stream{};
      if (deflateInit2(&stream, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
        throw Error("deflateInit2 failed");
      }
      const size_t bound = deflateBound(&stream, static_cast<uLong>(in_size));
      const size_t start = out->size();
      out->resize(start + bound);
      stream.next_in = const_cast<Bytef*>(in);
      stream.avail_in = static_cast<uInt>(in_size);
      stream.next_out = reinterpret_cast<Bytef*>(out->data() + start);
      stream.avail_out = static_cast<uInt>(bound);
      const int rc = deflate(&stream, Z_FINISH);
      deflateEnd(&stream);
      if (rc != Z_STREAM_END) throw Error("gzip compression failed");
      out->resize(start + (bound - stream.avail_out));
      return;
    }
    default: throw Error(fmt::format("compression codec {} is not supported for writing", to_string(codec)));
  }
}

}  // namespace fluxvla::io::parquet
