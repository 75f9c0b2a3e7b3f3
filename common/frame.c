/* Names and units of the frame channels (common/frame.h), from the one table. */
#include "common/frame.h"

#include <string.h>

const char *const frame_channel_names[FRAME_N_CHANNELS] = {
#define XX(name, unit) #name,
    FRAME_CHANNELS(XX)
#undef XX
};

const char *const frame_channel_units[FRAME_N_CHANNELS] = {
#define XX(name, unit) unit,
    FRAME_CHANNELS(XX)
#undef XX
};

int frame_channel_index(const char *name)
{
    for (int i = 0; name && i < FRAME_N_CHANNELS; i++)
        if (strcmp(name, frame_channel_names[i]) == 0)
            return i;
    return -1;
}
