/* Fuzz target: the strict JSON front end (common/json.h). Whatever it
 * accepts is a document cJSON reads too and that prints back to text the
 * strict parser accepts again; whatever it refuses comes with a reason. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "common/json.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char why[256] = "";
    cJSON *j = json_parse_strict((const char *)data, size, why, sizeof why);
    if (!j) {
        assert(why[0] != '\0');
        return 0;
    }
    char *again = cJSON_PrintUnformatted(j);
    if (again) { /* cJSON prints what it parsed: strict JSON again */
        cJSON *k = json_parse_strict(again, strlen(again), why, sizeof why);
        assert(k);
        assert(cJSON_Compare(j, k, 1));
        cJSON_Delete(k);
        free(again);
    }
    cJSON_Delete(j);
    return 0;
}
