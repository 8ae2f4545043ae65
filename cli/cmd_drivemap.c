/* cmd_drivemap.c - placeholder for `tripwatt drive-map` (issue 6). */
#include <stdio.h>

#include "commands.h"

int cmd_drive_map(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "tripwatt drive-map: not built yet\n");
    return 1;
}
