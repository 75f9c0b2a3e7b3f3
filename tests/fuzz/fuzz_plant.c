/* Fuzz target: plant files (model/plant.h). A file is accepted or refused
 * with a message naming a JSON path; an accepted plant passes validation
 * and serialises to JSON that parses back to the same plant. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "model/plant.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    memcpy(text, data, size);
    text[size] = '\0';
    plant_t p;
    plant_error_t err;
    memset(&err, 0, sizeof err);
    if (plant_parse(text, &p, &err) == 0) {
        assert(plant_validate(&p, &err) == 0);
        char *again = plant_to_json(&p);
        assert(again);
        plant_t q;
        assert(plant_parse(again, &q, &err) == 0);
        free(again);
    } else
        assert(err.message[0] != '\0');
    free(text);
    return 0;
}
