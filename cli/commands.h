/*
 * commands.h - subcommands of bin/tripwatt that live in their own files.
 * Each takes argv[0] = the subcommand name and returns the exit status
 * (0 ok, 2 bad input, 1 other failure).
 */
#ifndef TW_CLI_COMMANDS_H
#define TW_CLI_COMMANDS_H

/* cli/cmd_drivemap.c: tripwatt drive-map estimate ... */
int cmd_drive_map(int argc, char **argv);

#endif /* TW_CLI_COMMANDS_H */
