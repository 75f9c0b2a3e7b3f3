/* Fuzz target: configuration files (daemon/config.h). A text is accepted
 * or refused with a reason naming the line; a refused text changes nothing,
 * and an accepted one leaves every string NUL-terminated. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "daemon/config.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    config_t c, before;
    config_default(&c);
    before = c;
    char why[512] = "";
    int rc = config_parse(&c, (const char *)data, size, "fuzz.conf", why, sizeof why);
    if (rc) {
        assert(why[0] != '\0');
        assert(memcmp(&c, &before, sizeof c) == 0); /* a refused file changes nothing */
    } else {
        assert(memchr(c.bind, '\0', sizeof c.bind) && memchr(c.db, '\0', sizeof c.db));
        (void)config_check(&c, why, sizeof why);
    }
    return 0;
}
