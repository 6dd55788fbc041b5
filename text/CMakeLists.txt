# m23_text: caption text processing — tokenizer, vocabulary, left/right mirroring of captions, a
# lexicon part-of-speech tagger for HumanML3D's `word/POS` tokens. It needs only tensor/ (for
# m23::Error) and sits below both data/ (datasets write and mirror captions) and nn/ (text
# encoders map tokens to ids), so neither depends on the other (docs/ARCHITECTURE.md).
add_library(m23_text STATIC
  tokenize.cpp
  pos.cpp
  pos_lexicon.cpp
  vocabulary.cpp
  t2m_tokens.cpp
  utf8.cpp
  html_unescape.cpp
  clip_tokenizer.cpp
)
# ICU: Unicode categories, case mapping and normalization for CLIP's tokenizer; zlib: its .gz vocabulary.
pkg_check_modules(ICU REQUIRED IMPORTED_TARGET icu-uc)
find_package(ZLIB REQUIRED)
target_link_libraries(m23_text PUBLIC m23_tensor PRIVATE PkgConfig::ICU ZLIB::ZLIB nlohmann_json::nlohmann_json)
add_library(m23::text ALIAS m23_text)
