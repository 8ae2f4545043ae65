/*
 * client.h - tripwatt's client commands for the daemon (over libcurl):
 * upload, trips, trip, series, job, fleet (and later report, sensitivity,
 * scenarios, diagnose against a server).
 */
#ifndef TW_CLI_CLIENT_H
#define TW_CLI_CLIENT_H

/* Run client command argv[0] (argv[0] is the subcommand name, e.g. "upload")
 * with its arguments. Returns the process exit status (0 ok, 2 bad input,
 * 1 other failure), or -1 when argv[0] is not a client command. */
int client_main(int argc, char **argv);

#endif /* TW_CLI_CLIENT_H */
