/* The strict decimal rule (see num.h). */
#include "common/num.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char digits[] = "0123456789";

bool num_decimal(const char *s, double *out)
{
    const char *p = s + (*s == '-' || *s == '+');
    size_t ip = strspn(p, digits), fp = 0;
    p += ip;
    if (*p == '.') {
        fp = strspn(++p, digits);
        p += fp;
    }
    if (ip + fp == 0)
        return false;
    if (*p == 'e' || *p == 'E') {
        p++;
        p += *p == '+' || *p == '-';
        size_t ep = strspn(p, digits);
        if (ep == 0)
            return false;
        p += ep;
    }
    if (*p)
        return false;
    errno = 0;
    double d = strtod(s, NULL); /* the text is plain decimal: strtod reads all of it */
    if (errno || !isfinite(d))
        return false;
    *out = d;
    return true;
}
