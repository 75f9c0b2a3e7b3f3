/* Strict JSON (RFC 8259) in front of cJSON, for every request body torsiond
 * reads. cJSON alone accepts what a strict reader must refuse: data after
 * the value, a byte order mark, control bytes as whitespace, raw invalid
 * UTF-8, "\u0000" (which silently ends the string), lone surrogates, and it
 * keeps duplicate keys, of which cJSON_GetObjectItem then sees the first.
 * json_parse_strict checks the whole text first and hands cJSON only what
 * it has accepted. */
#ifndef TORSION_JSON_H
#define TORSION_JSON_H

#include <stddef.h>

#include <cjson/cJSON.h>

#include "common/buf.h"

#define JSON_MAX_DEPTH      64 /* arrays and objects open at once */
#define JSON_MAX_NUMBER_LEN 63 /* characters of one number (cJSON reads at most 63) */

/* Parses exactly one JSON value from text[0..len) (need not be
 * NUL-terminated), refusing anything RFC 8259 does not allow:
 * - nothing but the value and whitespace (space, tab, CR, LF) around it:
 *   no trailing data, no byte order mark, no other control bytes;
 * - numbers as the grammar says: no leading zeros ("0003"), no '+', no
 *   ".5", "1." or "1e"; at most JSON_MAX_NUMBER_LEN characters; finite as
 *   a double (1e999 is refused);
 * - strings of valid UTF-8 (RFC 3629), control characters escaped, only
 *   the escapes \" \\ \/ \b \f \n \r \t \uXXXX, surrogate escapes only as
 *   pairs, and no NUL (neither "\u0000" nor a raw 0 byte);
 * - no key twice in one object (compared after unescaping);
 * - at most JSON_MAX_DEPTH nested arrays and objects.
 *
 * Returns the tree (the caller frees it with cJSON_Delete), or NULL with
 * why filled: "<where>: <what>", where <where> is the byte offset
 * ("byte 16: trailing data after the JSON value") and, inside a value, the
 * JSON path before it, written as jq does (".load.k: byte 31: a number
 * cannot have a leading zero", ".list[2]: ..."). Paths start with '.' or
 * '[', so a caller names the body by prefixing "setpoints" to a path and
 * "setpoints: " to anything else (json_why_prefix does this). A duplicate
 * key gives its path: ".load.k: given twice". NULL text is refused like
 * an empty one. Out of memory: NULL with "out of memory". Thread-safe
 * (no state; cJSON's default allocator). */
cJSON *json_parse_strict(const char *text, size_t len, char *why, size_t why_len);

/* Writes "<name><msg>" when msg starts with a path ('.' or '['), else
 * "<name>: <msg>", into why[why_len]: "setpoints" and ".load.k: given twice"
 * give "setpoints.load.k: given twice". */
void json_why_prefix(char *why, size_t why_len, const char *name, const char *msg);

/* Sets every number in v (and below it) that is -0 or subnormal to 0, so
 * that cJSON prints neither "-0" nor "7.4e-323": call it on a document
 * before printing it. NULL is fine. */
void json_tidy_numbers(cJSON *v);

/* Appends v as compact JSON to b, numbers through buf_json_num with the
 * fewest significant digits (15 to 17) that read back as the same double
 * (-0 and subnormals as 0, non-finite as null). NULL appends null. */
void json_buf_value(buf_t *b, const cJSON *v);

#endif
