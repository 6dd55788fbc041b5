# m23_text: caption text processing — tokenizer, vocabulary, left/right mirroring of captions, a
# lexicon part-of-speech tagger for HumanML3D's `word/POS` tokens. It needs only tensor/ (for
# m23::Error) and sits below both geometry/ (datasets write and mirror captions) and nn/ (text
# encoders map tokens to ids), so neither depends on the other (a change to ../shared/DESIGN.md's
# layers: a tokenizer is neither a neural network nor geometry).
set(M23_TEXT_SOURCES
  tokenize.cpp
  pos.cpp
  pos_lexicon.cpp
  vocabulary.cpp
  t2m_tokens.cpp
)
if(M23_TEXT_SOURCES)
  add_library(m23_text STATIC ${M23_TEXT_SOURCES})
  target_link_libraries(m23_text PUBLIC m23_tensor)
else()
  add_library(m23_text INTERFACE)
  target_link_libraries(m23_text INTERFACE m23_tensor)
endif()
add_library(m23::text ALIAS m23_text)
