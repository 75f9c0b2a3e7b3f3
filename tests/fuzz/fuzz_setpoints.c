/* Fuzz target: setpoint bodies (daemon/backend.h, PUT /api/v1/setpoints).
 * A body is applied over a valid set or refused with a reason naming a
 * field; either way the result is a set the parser accepts again. */
#include <assert.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "daemon/backend.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    memcpy(text, data, size);
    text[size] = '\0';
    setpoints_t sp = {.mode = CTL_CONSTANT, .damping_Nspm = 1125, .epsilon = 3.9, .c_base_Nspm = 1125,
                      .smoothing_s = 5e-3, .k = 1, .a = 1, .load_kind = LOAD_SQUARE, .seed = 1,
                      .speed_factor = 1};
    char why[256] = "";
    int rc = backend_parse_setpoints(text, &sp, why, sizeof why);
    if (rc)
        assert(strncmp(why, "setpoints", 9) == 0);
    else
        assert(isfinite(sp.damping_Nspm) && isfinite(sp.epsilon) && isfinite(sp.k) &&
               isfinite(sp.a) && isfinite(sp.speed_factor));
    free(text);
    return 0;
}
