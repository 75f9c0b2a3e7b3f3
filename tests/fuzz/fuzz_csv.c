/* Fuzz target: CSV batches (ingest_csv). The first byte picks the
 * options (precision, strict, measurement filter, a small sample limit, no
 * time window, a batch holding samples already), the rest is the text; the
 * contract asserted on every outcome is in tests/fuzz/ingest_fuzz.h. */
#include <stddef.h>
#include <stdint.h>

#include "tests/fuzz/ingest_fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_run(INGEST_CSV, data, size);
    return 0;
}
