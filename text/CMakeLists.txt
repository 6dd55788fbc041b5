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
)
target_link_libraries(m23_text PUBLIC m23_tensor)
add_library(m23::text ALIAS m23_text)
