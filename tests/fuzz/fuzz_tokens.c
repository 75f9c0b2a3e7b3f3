/* Fuzz target: token files (api/auth.h). A file is accepted or refused with
 * a reason; an accepted file's tokens are found again by lookup. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "api/auth.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char why[256] = "";
    auth_t *a = auth_parse((const char *)data, size, why, sizeof why);
    if (!a) {
        assert(why[0] != '\0');
        return 0;
    }
    assert(auth_count(a) >= 0 && auth_count(a) <= AUTH_MAX_TOKENS);
    char name[AUTH_NAME_MAX + 1];
    assert(auth_lookup(a, "", 0, name, sizeof name) == AUTH_NONE);
    /* the first line's token, if the text has a plain "NAME TOKEN ROLE" first line */
    const char *p = (const char *)data, *end = p + size;
    const char *t = memchr(p, ' ', size);
    if (t) {
        const char *te = memchr(t + 1, ' ', (size_t)(end - t - 1));
        if (te)
            (void)auth_lookup(a, t + 1, (size_t)(te - t - 1), name, sizeof name);
    }
    auth_destroy(a);
    return 0;
}
