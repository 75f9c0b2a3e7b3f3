/* Numbers as people write them in configuration: the one strict decimal
 * rule of the config file and of its alarm specs. No hex, no inf or nan, no
 * blanks; pure and thread-safe. */
#ifndef TORSION_NUM_H
#define TORSION_NUM_H

#include <stdbool.h>

/* [+-](digits[.[digits]] | .digits)[(e|E)[+-]digits], the whole of s, and
 * finite: true with the value in *out; false (and *out untouched) for any
 * other text, including 0x10, inf, nan, "1 ", "", 1e999 and values below
 * DBL_MIN (4.9e-324: strtod reports the underflow). */
bool num_decimal(const char *s, double *out);

#endif
