# Bookkeeping of the `cmake -P` check scripts: a failed check prints one FAIL line and counts;
# finish_checks ends the script in an error naming how many failed. A function that calls fail
# hands the count back with set(failures ${failures} PARENT_SCOPE).
set(failures 0)
macro(fail what)
  message("FAIL ${what}")
  math(EXPR failures "${failures} + 1")
endmacro()
macro(finish_checks what)
  if(failures GREATER 0)
    message(FATAL_ERROR "${failures} ${what}")
  endif()
endmacro()
