# fluxvla::data — LeRobot datasets, the sample pipeline (windows, transforms, statistics,
# sources, sampler, loader, collators, online adapter) and tokenizers.
# Depends on io and core; never on libtorch.
fluxvla_add_library(data
  SOURCES
    lerobot/aloha_hdf5.cc
    lerobot/convert.cc
    lerobot/dataset.cc
    lerobot/episode_index.cc
    lerobot/info.cc
    lerobot/stats.cc
    lerobot/validate.cc
    lerobot/writer.cc
    data.cc
    pipeline/collator.cc
    pipeline/data_config.cc
    pipeline/image_ops.cc
    pipeline/loader.cc
    pipeline/normalization.cc
    pipeline/online_adapter.cc
    pipeline/sampler.cc
    pipeline/source.cc
    pipeline/transform.cc
    pipeline/transforms_image.cc
    pipeline/transforms_keys.cc
    pipeline/transforms_state.cc
    pipeline/transforms_text.cc
    pipeline/windows.cc
    tokenizers/action_bins.cc
    tokenizers/byte_level_bpe.cc
    tokenizers/pretokenizer.cc
    tokenizers/sentencepiece_tokenizer.cc
    tokenizers/tokenizers.cc
    tokenizers/unicode.cc
  PUBLIC_LIBS fluxvla::io
  PRIVATE_LIBS ${CMAKE_DL_LIBS})

# SentencePiece behind a dlopen'ed C shim (tokenizers/sentencepiece_shim.cc says why): never
# link libsentencepiece into a binary that also loads libprotobuf (libtorch does).
add_library(fluxvla_sentencepiece SHARED tokenizers/sentencepiece_shim.cc)
target_link_libraries(fluxvla_sentencepiece PRIVATE sentencepiece)  # Debian libsentencepiece-dev
set_target_properties(fluxvla_sentencepiece PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib
                                                       CXX_VISIBILITY_PRESET hidden)
add_dependencies(fluxvla_data fluxvla_sentencepiece)
target_compile_definitions(fluxvla_data PRIVATE
  FLUXVLA_SENTENCEPIECE_SHIM_PATH="$<TARGET_FILE:fluxvla_sentencepiece>")
