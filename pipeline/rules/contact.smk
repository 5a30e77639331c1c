# Contact laws (Ch. 2-3): curves of the report.
from pipeline.workflow import compax


rule contact_figures:
    output:
        directory(f"{RESULTS}/contact"),
    log:
        f"{RESULTS}/logs/contact.log",
    run:
        compax(["contact-figures", "--out", output[0]], log[0])
