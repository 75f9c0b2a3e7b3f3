/* Fuzz target: JSON batches, columnar and lists (ingest_json). The first byte picks the
 * options (precision, strict, measurement filter, a small sample limit, no
 * time window, a batch holding samples already), the rest is the text; the
 * contract asserted on every outcome is in tests/fuzz/ingest_fuzz.h. */
#include <stddef.h>
#include <stdint.h>

#include "tests/fuzz/ingest_fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_run(INGEST_JSON, data, size);
    return 0;
}
