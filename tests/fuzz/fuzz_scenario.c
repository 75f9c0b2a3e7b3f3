/* Fuzz target: POST /api/v1/scenario bodies (backend_parse_scenario). A body
 * is a start-up, a load change, both, or refused with a reason that names
 * the scenario; never a crash. */
#include <assert.h>
#include <stdbool.h>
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
    bool startup = true, load = true;
    char why[256] = "";
    int rc = backend_parse_scenario(text, &sp, &startup, &load, why, sizeof why);
    if (rc) {
        assert(strncmp(why, "scenario", 8) == 0);
        assert(!startup && !load);
    } else
        assert(startup || load);
    free(text);
    return 0;
}
