"""What every layer needs: the error a user can mend, the parameter-file reader."""
