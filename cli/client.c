/* client.c - placeholder until the daemon's client commands land. */
#include "client.h"

int client_main(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    return -1;
}
