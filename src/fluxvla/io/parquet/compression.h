// Page compression codecs: UNCOMPRESSED, SNAPPY, ZSTD, GZIP (zlib). Other codecs are rejected
// with a FormatError naming the codec. Decompression is bounded: the output size comes from
// the page header and any mismatch (or a corrupt stream) is an error, never an overrun.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "fluxvla/io/parquet/metadata.h"

namespace fluxvla::io::parquet {

// Decompresses exactly `out_size` bytes into `out`. Throws FormatError("<context>: ...").
void decompress(Codec codec, const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size,
                const std::string& context);

// Appends the compressed form of [in, in + in_size) to *out.
void compress(Codec codec, const uint8_t* in, size_t in_size, std::string* out);

bool codec_supported(Codec codec);

}  // namespace fluxvla::io::parquet
