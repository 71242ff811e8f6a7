// A Worker for pages opened from a file:// path.
//
// Browsers refuse `new Worker(url)` for a file:// URL, so the theme's search worker could never
// start when the site is opened from disk. Under file:// this replaces `Worker` with an object
// that runs the worker's script in a hidden iframe of the same page (same origin, so the page
// can reach into it) and passes messages both ways through the Worker interface: postMessage,
// "message" events and onmessage. Served over http(s) the browser's own Worker is left alone.
(function () {
  "use strict";
  if (location.protocol !== "file:") return;

  class FileWorker extends EventTarget {
    constructor(url) {
      super();
      this.onmessage = null;
      this.onerror = null;
      this._pending = [];
      this._loaded = false;
      this._frame = document.createElement("iframe");
      this._frame.hidden = true;
      this._frame.setAttribute("aria-hidden", "true");
      this._frame.setAttribute("tabindex", "-1");
      (document.body || document.documentElement).appendChild(this._frame);
      const scope = this._frame.contentWindow;
      // the worker's postMessage(data) reaches this object, asynchronously as a worker's would
      scope.postMessage = (data) => setTimeout(() => this._emit(new MessageEvent("message", { data })));
      const script = scope.document.createElement("script");
      script.src = new URL(url, location.href).href;
      script.onload = () => {
        this._loaded = true;
        this._pending.splice(0).forEach((data) => this._deliver(data));
      };
      script.onerror = () => this._emit(new Event("error"));
      scope.document.head.appendChild(script);
    }

    _emit(event) {
      const handler = event.type === "message" ? this.onmessage : this.onerror;
      if (typeof handler === "function") handler.call(this, event);
      this.dispatchEvent(event);
    }

    _deliver(data) {
      const scope = this._frame.contentWindow;
      scope.dispatchEvent(new scope.MessageEvent("message", { data }));
    }

    postMessage(data) {
      if (this._loaded) this._deliver(data);
      else this._pending.push(data);
    }

    terminate() {
      this._frame.remove();
    }
  }

  window.Worker = FileWorker;
})();
