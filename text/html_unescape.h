#pragma once
// HTML character references replaced as Python's html.unescape does (the rule CLIP's tokenizer
// applies to captions, twice): "&#NNN;" / "&#xHH;" (the ';' optional) by the code point, with the
// HTML5 exceptions (0 and 0x80-0x9F read as Windows-1252, surrogates and numbers past U+10FFFF as
// U+FFFD, noncharacters and most controls dropped); "&name;" by the WHATWG table of 2,231 names
// (text/html5_entities.inc), and a name without ';' by its longest prefix that is a legacy name
// ("&ampx" -> "&x"); anything else is left as it is.
#include <string>
#include <string_view>

namespace m23::text {

// `s` and the result are UTF-32.
std::u32string html_unescape(std::u32string_view s);

}  // namespace m23::text
